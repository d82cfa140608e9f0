"""The built-in agents: scripted surgeon, scripted expert, random, simulated operators, input devices,
checkpoints and ``package.module:factory`` plug-ins (registered in this order)."""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.agents.registry import AgentConfig, AgentContext
from sherlearn.errors import ConfigError
from sherlearn.teleop.operators import MODES, POSTURES

Observation = dict[str, NDArray[np.float32]]


class RandomPolicy:
    """Uniform random nominal twists within ``scale`` times the env's action bound (seeded)."""

    def __init__(self, seed: int | None = None, scale: float = 0.5) -> None:
        from sherlearn.env.vessel_env import action_bound

        self.bound = action_bound().astype(float) * scale
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, observation: Observation) -> NDArray[np.float32]:
        return self.rng.uniform(-self.bound, self.bound).astype(np.float32)


@AgentConfig.register_subclass("scripted")
@dataclass(frozen=True)
class ScriptedConfig(AgentConfig):
    """The scripted surgeon (sherlearn.teleop.scripted): deterministic, no seed."""

    usage = "scripted"

    def build(self, ctx: AgentContext) -> Any:
        from sherlearn.teleop.scripted import ScriptedSurgeon

        return ScriptedSurgeon()


@AgentConfig.register_subclass("random")
@dataclass(frozen=True)
class RandomConfig(AgentConfig):
    """Uniform random twists, seeded by the episode's seed."""

    usage = "random"
    scale: float = 0.5

    def build(self, ctx: AgentContext) -> Any:
        return RandomPolicy(ctx.seed, self.scale)


OPERATOR_USAGE = (f"operator:{'|'.join(MODES)}:{'|'.join(POSTURES)}[:SURGEON_SEED]"
                  "[:v0|v1|auto]")
_WORLDS = ("v0", "v1", "auto")


@AgentConfig.register_subclass("operator")
@dataclass(frozen=True)
class OperatorConfig(AgentConfig):
    """A simulated surgeon of sherlearn.teleop.operators: its skill from ``surgeon_seed``,
    its trial noise from the seed it is built with (``reset(seed=...)``); ``world``: its brain
    (``auto``: v1 on a v1 environment, the v0 brain otherwise); ``day``: the paper's day of
    its trials (1-5; 0: from each trial's seed, v1 only)."""

    usage = OPERATOR_USAGE
    mode: str = "bmat"
    posture: str = "sitting"
    surgeon_seed: int = 0
    world: str = "auto"
    day: int = 0

    def __post_init__(self) -> None:
        if self.mode not in MODES or self.posture not in POSTURES or self.world not in _WORLDS:
            raise ConfigError(f"bad operator {self.spec()!r}; use {OPERATOR_USAGE}")

    @classmethod
    def from_args(cls, args: str | None) -> AgentConfig:
        parts = (args or "").split(":")
        spec = f"operator:{args}" if args is not None else "operator"
        world = parts.pop().lower() if len(parts) > 2 and parts[-1].lower() in _WORLDS \
            else "auto"
        if len(parts) not in (2, 3) or parts[0].lower() not in MODES or \
                parts[1].lower() not in POSTURES:
            raise ConfigError(f"bad operator spec {spec!r}; use {OPERATOR_USAGE}")
        if len(parts) == 3 and not parts[2].isdigit():
            raise ConfigError(f"bad operator spec {spec!r}: SURGEON_SEED must be an integer")
        return cls(parts[0].lower(), parts[1].lower(), int(parts[2]) if len(parts) == 3 else 0,
                   world)

    def spec(self) -> str:
        tail = f":{self.surgeon_seed}" if self.surgeon_seed else ""
        tail += f":{self.world}" if self.world != "auto" else ""
        return f"operator:{self.mode}:{self.posture}{tail}"

    def build(self, ctx: AgentContext) -> Any:
        from sherlearn.teleop.operators import make_operator

        op = make_operator(self.mode, self.posture, seed=self.surgeon_seed,
                           control_dt_s=ctx.control_dt_s, world=self.world, day=self.day)
        if ctx.seed is not None:
            op.reset(seed=ctx.seed)
        return op


SHARED_DEVICES = ("keyboard", "gamepad", "network")
"""Devices of which one drives both arms."""


@AgentConfig.register_subclass("device")
@dataclass(frozen=True)
class DeviceConfig(AgentConfig):
    """Input devices (sherlearn.teleop.devices) through the BMAT mapping; ``none`` holds an
    arm. The agent is built closed: the caller opens it (``agent.open()``) and closes it."""

    usage = "device:RIGHT[:LEFT]"
    right: str = "keyboard"
    left: str = "keyboard"
    listen: str = "127.0.0.1:5055"
    key_file: str | None = None
    strict: bool = True

    def __post_init__(self) -> None:
        from sherlearn.teleop.devices import DEVICE_NAMES

        for arm, name in (("right", self.right), ("left", self.left)):
            if name not in (*DEVICE_NAMES, "none"):
                raise ConfigError(f"unknown {arm} device {name!r}; choose one of: "
                                  f"{', '.join((*DEVICE_NAMES, 'none'))}")

    @classmethod
    def from_args(cls, args: str | None) -> AgentConfig:
        right, _, left = (args or "keyboard").partition(":")
        return cls(right, left or right)

    def spec(self) -> str:
        return f"device:{self.right}:{self.left}"

    def network_options(self) -> dict[str, Any]:
        """--listen and the shared key of the network device; ConfigError says what is wrong."""
        from sherlearn.teleop.devices.auth import listener_key, parse_listen

        host, port = parse_listen(self.listen)
        return {"host": host, "port": port, "key": listener_key(host, port, self.key_file)}

    def devices(self) -> dict[str, Any]:
        """The device of each arm (not opened); a shared device drives both."""
        from sherlearn.teleop.devices import make_device

        shared: dict[str, Any] = {}
        devices: dict[str, Any] = {}
        for arm, name in (("right", self.right), ("left", self.left)):
            if name == "none":
                continue
            if name in SHARED_DEVICES:
                if name not in shared:
                    kw = self.network_options() if name == "network" else {}
                    shared[name] = make_device(name, **kw)
                devices[arm] = shared[name]
            else:
                devices[arm] = make_device(name, arm=arm)
        return devices

    def build(self, ctx: AgentContext) -> Any:
        from sherlearn.teleop.devices import DeviceTeleop

        return DeviceTeleop(self.devices(), strict=self.strict)


def env_features() -> dict[str, dict[str, object]]:
    """The environment's observation and action features (lerobot layout)."""
    from sherlearn.features import ACTION_FEATURE, OBSERVATION_FEATURES, VISION_FEATURE

    return {f.key: f.lerobot() for f in (*OBSERVATION_FEATURES, VISION_FEATURE, ACTION_FEATURE)}


def check_deployable(agent: AgentConfig, robot: str) -> None:
    """Refuse a checkpoint agent that reads the simulator's waypoint on ``robot`` ``"ros"``
    (:func:`sherlearn.policies.inputs.check_deployable`); other agents pass."""
    if getattr(agent, "labels_with_the_expert", False) and robot == "ros":
        raise ConfigError("--agent dagger: its teacher, the scripted expert, steers by the "
                          "simulator's waypoint, which the real pair has not; record DAgger "
                          "rollouts on --robot sim")
    if isinstance(agent, CheckpointConfig) and robot == "ros":
        from sherlearn.policies.inputs import check_deployable as check

        check(agent.path, robot)


def needs_vision(agent: AgentConfig) -> bool:
    """A checkpoint agent that reads ``observation.vision``: its environment runs the vision
    step whatever the world's default (the real pair: from its camera topic)."""
    if not isinstance(agent, CheckpointConfig):
        return False
    from sherlearn.policies.inputs import reads_vision

    return reads_vision(agent.path)


@AgentConfig.register_subclass("checkpoint")
@dataclass(frozen=True)
class CheckpointConfig(AgentConfig):
    """A trained policy folder (``sherlearn train``'s, or ``lerobot-train``'s
    ``pretrained_model``), loaded once per process; a checkpoint whose features differ from
    the environment's is refused (one line)."""

    usage = "checkpoint:DIR (or a checkpoint folder)"
    per_process = True
    path: str = ""

    @classmethod
    def from_args(cls, args: str | None) -> AgentConfig:
        if not args or not Path(args).is_dir():
            raise ConfigError(f"checkpoint:{args or ''}: no such folder: {args or '(none)'}")
        return cls(str(Path(args)))

    def spec(self) -> str:
        return f"checkpoint:{self.path}"

    def build(self, ctx: AgentContext) -> Any:
        from sherlearn.policies.camera import with_cameras
        from sherlearn.policies.loader import load_policy
        from sherlearn.policies.policy import at_control_rate

        try:
            policy = load_policy(Path(self.path), env_features())
        except (ValueError, KeyError, FileNotFoundError, OSError) as err:
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise ConfigError(f"cannot load the checkpoint {self.path}: {msg}") from None
        # a camera input is rendered when the policy is asked (inside AtRate: at its rate)
        return at_control_rate(with_cameras(policy), round(1.0 / ctx.control_dt_s))


def _first_line(err: BaseException) -> str:
    return str(err).splitlines()[0] if str(err) else ""


def _takes_context(factory: Callable[..., Any]) -> bool:
    """Whether ``factory`` has a required positional parameter (it gets the AgentContext)."""
    try:
        params = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
               for p in params)


@AgentConfig.register_subclass("factory")
@dataclass(frozen=True)
class FactoryConfig(AgentConfig):
    """``package.module:factory``: ``factory()`` (or ``factory(ctx)`` where it takes a
    positional argument: the :class:`AgentContext`) returns the policy."""

    usage = "package.module:factory"
    target: str = ""

    @classmethod
    def from_args(cls, args: str | None) -> AgentConfig:
        mod, _, attr = (args or "").partition(":")
        if not (mod and attr):
            raise ConfigError(f"factory:{args or ''}: use package.module:factory")
        return cls(args or "")

    def spec(self) -> str:
        return self.target

    def _factory(self) -> Callable[..., Any]:
        mod_name, _, attr = self.target.partition(":")
        try:
            mod = importlib.import_module(mod_name)
        except Exception as err:  # noqa: BLE001 - any import failure is the user's module
            raise ConfigError(f"policy {self.target!r}: cannot import module {mod_name!r} "
                              f"({type(err).__name__}: {_first_line(err)})") from None
        factory: Callable[..., Any] | None = getattr(mod, attr, None)
        if not callable(factory):
            raise ConfigError(f"policy {self.target!r}: module {mod_name!r} has no callable "
                              f"{attr!r}")
        return factory

    def build(self, ctx: AgentContext) -> Any:
        factory = self._factory()
        attr = self.target.partition(":")[2]
        try:
            policy = factory(ctx) if _takes_context(factory) else factory()
        except Exception as err:  # noqa: BLE001
            raise ConfigError(f"policy {self.target!r}: {attr}() raised {type(err).__name__}: "
                              f"{err}") from None
        if not callable(policy):
            raise ConfigError(f"policy {self.target!r}: {attr}() must return a callable "
                              "observation -> 12-vector")
        return policy


@AgentConfig.register_subclass("expert")
@dataclass(frozen=True)
class ExpertConfig(AgentConfig):
    """The scripted expert (sherlearn.teleop.expert): smooth, band-limited, human-range
    forces, the left hand turning the eye; deterministic, no seed."""

    usage = "expert"

    def build(self, ctx: AgentContext) -> Any:
        from sherlearn.teleop.expert import ScriptedExpert

        return ScriptedExpert(control_dt_s=ctx.control_dt_s)


def register_agent(name: str, factory: Callable[[AgentContext], Any],
                   usage: str = "") -> type[AgentConfig]:
    """Register ``factory(ctx) -> policy`` under ``name`` without writing a config class
    (the class is made here; it is not picklable, so such an agent runs in this process:
    record, teleop, eval with one worker)."""
    def build(self: AgentConfig, ctx: AgentContext) -> Any:
        return factory(ctx)

    cls = type(f"{name}_AgentConfig", (AgentConfig,),
               {"build": build, "usage": usage or name, "__module__": __name__})
    cls = dataclass(frozen=True)(cls)
    return AgentConfig.register_subclass(name)(cls)


@AgentConfig.register_subclass("reallog")
@dataclass(frozen=True)
class RealLogConfig(AgentConfig):
    """The real SHER logs' protocol (sherlearn.teleop.operators.single_hand): one hand on the
    right handle, cooperative, no force control (run it with ``--safety off`` for the logs'
    condition); its skill from ``surgeon_seed``, its trial noise from the seed it is built with."""

    usage = "reallog[:SURGEON_SEED]"
    surgeon_seed: int = 0

    @classmethod
    def from_args(cls, args: str | None) -> AgentConfig:
        if args is not None and not args.isdigit():
            raise ConfigError(f"bad agent spec 'reallog:{args}'; use {cls.usage}")
        return cls(int(args) if args else 0)

    def spec(self) -> str:
        return f"reallog:{self.surgeon_seed}" if self.surgeon_seed else "reallog"

    def build(self, ctx: AgentContext) -> Any:
        from sherlearn.teleop.operators.single_hand import SingleHandOperator

        op = SingleHandOperator(seed=self.surgeon_seed, control_dt_s=ctx.control_dt_s)
        if ctx.seed is not None:
            op.reset(seed=ctx.seed)
        return op
