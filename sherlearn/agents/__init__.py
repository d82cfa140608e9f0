"""Who drives: one registry of agents (layer 5, above teleop and policies).

    parse_agent(spec) -> AgentConfig          the one spelling, in record, eval, teleop, study
    make_agent(config, seed, control_dt_s)    -> policy: obs -> (12,), reset(), before_step(env)

=====================================  ==========================================
spec                                   agent
=====================================  ==========================================
``scripted``                           the scripted surgeon
``random``                             uniform random twists (seeded)
``operator:MODE:POSTURE[:SEED]``       a simulated surgeon (bmat|bmac, sitting|standing)
``device:RIGHT[:LEFT]``                input devices (keyboard, spacemouse, ...)
``checkpoint:DIR`` or a folder         a trained policy (sherlearn.policies.loader)
``package.module:factory``             a plug-in factory
``expert``                             the scripted expert (sherlearn.teleop.expert)
``reallog[:SEED]``                     the real logs' protocol (one hand, cooperative)
``dagger:DIR[:BETA]``                  a checkpoint drives, the expert labels (record)
=====================================  ==========================================

More: ``@AgentConfig.register_subclass("name")`` on a frozen dataclass (see
:mod:`sherlearn.agents.registry`), or :func:`register_agent` for a bare factory.
"""

from sherlearn.agents.builtin import (
    CheckpointConfig,
    DeviceConfig,
    FactoryConfig,
    OperatorConfig,
    RandomConfig,
    RandomPolicy,
    ScriptedConfig,
    env_features,
    register_agent,
)
from sherlearn.agents.dagger import DaggerConfig, TeacherLabelled
from sherlearn.agents.registry import (
    PLUGIN_MODULES,
    AgentConfig,
    AgentContext,
    agent_choices,
    agent_names,
    make_agent,
    parse_agent,
)

__all__ = [
    "PLUGIN_MODULES", "AgentConfig", "AgentContext", "CheckpointConfig", "DaggerConfig",
    "DeviceConfig", "TeacherLabelled",
    "FactoryConfig", "OperatorConfig", "RandomConfig", "RandomPolicy", "ScriptedConfig",
    "agent_choices", "agent_names", "env_features", "make_agent", "parse_agent",
    "register_agent",
]
