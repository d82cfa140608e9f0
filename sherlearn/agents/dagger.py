"""A learner that drives while a teacher labels: the rollouts of DAgger (Ross, Gordon and
Bagnell 2011, "A reduction of imitation learning and structured prediction to no-regret online
learning"), for ``sherlearn record --agent dagger:CKPT``.

    observation --> learner (a checkpoint)  --> executed (through the safety layer, as always)
               \\-> teacher (the scripted expert, run in the learner's states) --> label

Behaviour cloning trains on the states the demonstrator visits; its own small errors take it to
states no demonstration shows, where it has no answer (covariate shift: its error compounds with
the horizon). Recording the learner's own rollouts with the teacher's command as the ``action``
column, and training on those beside the demonstrations, teaches the answers in the states the
learner reaches. The teacher sees the same observation stream every tick (its filters and
perception run as if it drove), so its label is the command it would give from here.

``beta``: the probability, per tick, that the teacher's command is executed instead (DAgger's
mixture; 0, the default: the learner always drives). The dataset's ``safety.*`` columns are the
safety layer's decision on the command executed; ``action`` is always the teacher's label (the
episode's condition says so: ``action_labels``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from sherlearn.agents.builtin import CheckpointConfig
from sherlearn.agents.registry import AgentConfig, AgentContext
from sherlearn.errors import ConfigError

Observation = dict[str, NDArray[np.float32]]


class TeacherLabelled:
    """Callable agent: executes ``learner``'s command (or, with probability ``beta`` per tick,
    ``teacher``'s) and keeps ``teacher``'s as :attr:`label` for the recorder."""

    labels_actions = True

    def __init__(self, learner: Any, teacher: Any, beta: float = 0.0, seed: int | None = None,
                 describe: dict[str, Any] | None = None) -> None:
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1]; got {beta}")
        self.learner, self.teacher, self.beta, self.seed = learner, teacher, beta, seed
        self.rng = np.random.default_rng(seed)
        self.label: NDArray[np.float32] = np.zeros(12, dtype=np.float32)
        self.description = dict(describe or {}, beta=beta)

    def reset(self) -> None:
        for agent in (self.learner, self.teacher):
            reset = getattr(agent, "reset", None)
            if callable(reset):
                reset()

    def before_step(self, env: Any) -> None:
        hook = getattr(self.learner, "before_step", None)
        if callable(hook):
            hook(env)

    def __call__(self, observation: Observation) -> NDArray[np.float32]:
        self.label = np.asarray(self.teacher(observation), dtype=np.float32)
        executed = np.asarray(self.learner(observation), dtype=np.float32)
        if self.beta > 0.0 and self.rng.random() < self.beta:
            return self.label.copy()
        return executed


@AgentConfig.register_subclass("dagger")
@dataclass(frozen=True)
class DaggerConfig(AgentConfig):
    """A checkpoint drives while the scripted expert labels each tick (the rollouts of DAgger,
    sherlearn.agents.dagger): record them with ``sherlearn record --agent dagger:DIR[:BETA]``;
    the ``action`` column holds the expert's command, ``safety.*`` the executed one's."""

    usage = "dagger:DIR[:BETA]"
    per_process = True
    labels_with_the_expert: ClassVar[bool] = True  # refused on --robot ros (check_deployable)
    path: str = ""
    beta: float = 0.0

    @classmethod
    def from_args(cls, args: str | None) -> AgentConfig:
        path, beta = args or "", ""
        head, sep, tail = path.rpartition(":")
        if sep and not Path(path).is_dir():
            path, beta = head, tail
        try:
            b = float(beta) if beta else 0.0
        except ValueError:
            raise ConfigError(f"dagger:{args}: BETA must be a number in [0, 1]; use "
                              f"{cls.usage}") from None
        if not path or not Path(path).is_dir():
            raise ConfigError(f"dagger:{args or ''}: no such checkpoint folder: "
                              f"{path or '(none)'}; use {cls.usage}")
        if not 0.0 <= b <= 1.0:
            raise ConfigError(f"dagger:{args}: BETA must be in [0, 1], got {b}")
        return cls(str(Path(path)), b)

    def spec(self) -> str:
        return f"dagger:{self.path}" + (f":{self.beta:g}" if self.beta else "")

    def build(self, ctx: AgentContext) -> Any:
        from sherlearn.teleop.expert import ScriptedExpert

        learner = CheckpointConfig(self.path).build(ctx)
        return TeacherLabelled(learner, ScriptedExpert(control_dt_s=ctx.control_dt_s),
                               self.beta, ctx.seed,
                               describe={"learner": self.path, "teacher": "expert"})
