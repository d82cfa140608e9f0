"""The registry of who drives: named agent configs, one spelling, one factory.

    parse_agent("operator:bmat:sitting") -> OperatorConfig(mode="bmat", posture="sitting")
    make_agent(config, seed, control_dt_s) -> policy: obs -> (12,) nominal twist,
                                              optional reset() and before_step(env)

Every kind of agent is a frozen dataclass subclass of :class:`AgentConfig`, registered on the
class by name, the way lerobot registers its policy configs (``draccus.ChoiceRegistry``)::

    @AgentConfig.register_subclass("still")
    @dataclass(frozen=True)
    class StillConfig(AgentConfig):
        usage = "still"
        def build(self, ctx: AgentContext) -> Any:
            return lambda obs: np.zeros(12, np.float32)

A spec is ``NAME`` or ``NAME:ARGS`` for a registered NAME, a checkpoint folder, or
``package.module:factory``. Plug-ins register themselves when their module is imported: the
modules of :data:`PLUGIN_MODULES` and those of the ``sherlearn.agents`` entry-point group are
imported before a spec is looked up (Python caches the imports).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from sherlearn.errors import ConfigError
from sherlearn.params import CONTROL_DT_S

ENTRY_POINT_GROUP = "sherlearn.agents"
#: modules that register agents when imported (a missing one is skipped); the built-ins first
PLUGIN_MODULES: tuple[str, ...] = ("sherlearn.agents.builtin",)

C = TypeVar("C", bound="type[AgentConfig]")


@dataclass(frozen=True)
class AgentContext:
    """What a factory may use of the session that runs the agent.

    Attributes:
        seed: the seed of the episode (eval) or of the session (record, teleop).
        control_dt_s: the control period of the robot pair [s].
        mode, posture: the recorded condition (``bmat``/``bmac``, ``sitting``/``standing``).
    """

    seed: int | None = None
    control_dt_s: float = CONTROL_DT_S
    mode: str = "bmat"
    posture: str = "sitting"

    def __post_init__(self) -> None:
        from sherlearn.teleop.operators import MODES, POSTURES

        if self.mode not in MODES:
            raise ConfigError(f"unknown mode {self.mode!r}; choose one of: {', '.join(MODES)}")
        if self.posture not in POSTURES:
            raise ConfigError(f"unknown posture {self.posture!r}; choose one of: "
                              f"{', '.join(POSTURES)}")


@dataclass(frozen=True)
class AgentConfig:
    """Base of every agent config (a frozen, picklable dataclass: it travels to workers).

    Class attributes of a subclass: ``name`` (set by :meth:`register_subclass`), ``usage``
    (its spelling in help texts), ``per_process`` (build once per process and reset per
    episode, e.g. checkpoints whose weights are slow to load; otherwise built per episode).
    """

    _choices: ClassVar[dict[str, type[AgentConfig]]] = {}
    name: ClassVar[str] = ""
    usage: ClassVar[str] = ""
    per_process: ClassVar[bool] = False

    @classmethod
    def register_subclass(cls, name: str) -> Callable[[C], C]:
        """Class decorator: register a config class under ``name`` (its spec's first word)."""
        def deco(sub: C) -> C:
            old = cls._choices.get(name)
            if old is not None and old.__qualname__ != sub.__qualname__:
                raise ConfigError(f"agent {name!r} is registered already ({old.__qualname__})")
            sub.name = name
            cls._choices[name] = sub
            return sub

        return deco

    @classmethod
    def get_choice_class(cls, name: str) -> type[AgentConfig]:
        load_plugins()
        if name not in cls._choices:
            raise ConfigError(f"unknown agent {name!r}; choose one of: {', '.join(cls._choices)}")
        return cls._choices[name]

    @classmethod
    def get_known_choices(cls) -> dict[str, type[AgentConfig]]:
        load_plugins()
        return dict(cls._choices)

    @classmethod
    def from_args(cls, args: str | None) -> AgentConfig:
        """The config of ``NAME:ARGS`` (``args`` None: the bare ``NAME``)."""
        if args:
            raise ConfigError(f"agent {cls.name!r} takes no arguments, got {cls.name}:{args}")
        return cls()

    def spec(self) -> str:
        """The canonical spelling (``parse_agent(c.spec()) == c``)."""
        return self.name

    def build(self, ctx: AgentContext) -> Any:
        raise NotImplementedError


def load_plugins() -> None:
    """Import the modules that register agents (cheap after the first call: sys.modules)."""
    for mod in PLUGIN_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name != mod:
                raise
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        importlib.import_module(ep.value.partition(":")[0])


def agent_names() -> list[str]:
    """The registered agent names, in registration order."""
    return list(AgentConfig.get_known_choices())


def agent_choices() -> str:
    """The spellings, for help texts and errors: ``scripted, random, operator:MODE:...``."""
    return ", ".join(c.usage or c.name for c in AgentConfig.get_known_choices().values())


def is_factory_spec(spec: str) -> bool:
    """``package.module:attr``, every part an identifier."""
    mod, _, attr = spec.partition(":")
    return bool(mod and attr) and all(p.isidentifier() for p in (*mod.split("."), attr))


def parse_agent(spec: str, what: str = "agent") -> AgentConfig:
    """The config a spec names: a registered ``NAME[:ARGS]``, a checkpoint folder, or
    ``package.module:factory``.

    Raises:
        ConfigError: an unknown spec or bad arguments; the message says what to pass (``what``
            names the thing in it, e.g. ``policy``).
    """
    choices = AgentConfig.get_known_choices()
    name, sep, args = spec.partition(":")
    if name in choices:
        return choices[name].from_args(args if sep else None)
    if spec and Path(spec).is_dir() and "checkpoint" in choices:
        return choices["checkpoint"].from_args(spec)
    if is_factory_spec(spec) and "factory" in choices:
        return choices["factory"].from_args(spec)
    hint = f" (no such folder: {spec})" if ("/" in spec or spec.startswith(".")) else ""
    raise ConfigError(f"unknown {what} {spec!r}{hint}; pass {agent_choices()}")


def make_agent(config: AgentConfig, seed: int | None = None,
               control_dt_s: float | None = None, *, mode: str = "bmat",
               posture: str = "sitting") -> Any:
    """Build the agent of ``config``: a callable obs -> (12,) nominal twist, optionally with
    ``reset()`` and ``before_step(env)``. ``control_dt_s``: the environment's control period
    (default the simulated pair's); ``mode``/``posture``: the condition, for plug-ins."""
    ctx = AgentContext(seed, CONTROL_DT_S if control_dt_s is None else control_dt_s, mode,
                       posture)
    return config.build(ctx)
