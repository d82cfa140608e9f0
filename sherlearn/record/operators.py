"""Operator lookup for ``sherlearn record --operator NAME``: a name -> a policy factory.

An operator is what produces the nominal 12-D twist while recording: the scripted surgeon, a
simulated human (BMAT/BMAC, sitting/standing), or a real input device. A factory takes the
session's :class:`OperatorSpec` and returns an :class:`Operator`.

Plugging in a new one (e.g. the simulated operators in ``sherlearn/teleop/``)::

    from sherlearn.record.operators import register_operator

    @register_operator("simulated")
    def make_simulated(spec):           # spec.mode, spec.posture, spec.seed
        return SimulatedOperator(mode=spec.mode, posture=spec.posture, seed=spec.seed)

and add the module to :data:`PLUGIN_MODULES` (imported lazily on first lookup), or pass
``--operator package.module:factory`` without registering anything.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError

MODES = ("bmat", "bmac")
POSTURES = ("sitting", "standing")

#: modules that register operators when imported (a missing one is skipped)
PLUGIN_MODULES: tuple[str, ...] = ("sherlearn.teleop.operators",)


@dataclass(frozen=True)
class OperatorSpec:
    """The session settings a factory may use.

    Attributes:
        mode: ``bmat`` (bimanual teleoperation) or ``bmac`` (bimanual cooperative).
        posture: ``sitting`` or ``standing``.
        seed: the session's first seed (it seeds the operator itself).
        control_dt_s: the control period of the robot pair [s].
    """

    mode: str = "bmat"
    posture: str = "sitting"
    seed: int = 0
    control_dt_s: float = 0.01

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"unknown mode {self.mode!r}; choose one of: {', '.join(MODES)}")
        if self.posture not in POSTURES:
            raise ConfigError(f"unknown posture {self.posture!r}; choose one of: "
                              f"{', '.join(POSTURES)}")


class Operator(Protocol):
    """obs -> nominal twist (12,). Optional: ``reset()``, ``before_step(env)`` (writes
    ``env.handle_wrench`` / ``env.pedal`` in cooperative mode)."""

    def __call__(self, observation: dict[str, NDArray[np.float32]]) -> NDArray[np.floating]: ...


OperatorFactory = Callable[[OperatorSpec], Any]
_REGISTRY: dict[str, OperatorFactory] = {}
_plugins_loaded = False


def register_operator(name: str, factory: OperatorFactory | None = None) -> Any:
    """Register ``factory`` under ``name``; usable as a decorator."""
    def deco(fn: OperatorFactory) -> OperatorFactory:
        _REGISTRY[name] = fn
        return fn

    return deco(factory) if factory is not None else deco


def _scripted(spec: OperatorSpec) -> Any:
    from sherlearn.teleop.scripted import ScriptedSurgeon

    return ScriptedSurgeon()


def _simulated(spec: OperatorSpec) -> Any:
    """The simulated surgeon of sherlearn.teleop (BMAT devices or BMAC handles, posture)."""
    from sherlearn.teleop.operators import make_operator as make_simulated

    return make_simulated(spec.mode, spec.posture, seed=spec.seed,
                          control_dt_s=spec.control_dt_s)


register_operator("scripted", _scripted)
register_operator("simulated", _simulated)


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for mod in PLUGIN_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name != mod:
                raise


def operator_names() -> list[str]:
    """The registered operator names."""
    _load_plugins()
    return sorted(_REGISTRY)


def make_operator(name: str, spec: OperatorSpec | None = None) -> Any:
    """Build the operator ``name`` (a registered name, or ``package.module:factory``)."""
    spec = spec or OperatorSpec()
    _load_plugins()
    if name in _REGISTRY:
        return _REGISTRY[name](spec)
    if ":" in name:
        mod_name, _, attr = name.partition(":")
        try:
            factory = getattr(importlib.import_module(mod_name), attr)
        except (ImportError, AttributeError) as err:
            raise ConfigError(f"cannot load operator {name!r}: {err}") from None
        return factory(spec)
    raise ConfigError(f"unknown operator {name!r}; choose one of: {', '.join(operator_names())}"
                      " (or package.module:factory)")
