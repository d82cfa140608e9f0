"""sherlearn: learning from demonstration on a bimanual SHER pair with adaptive sclera force
control in the loop of every action.

Light on import: ``import sherlearn`` loads nothing heavy (not even gymnasium).

The packages, in the order the data flows (each a layer that imports only those below it;
tests/test_layout.py holds the order): who drives (sherlearn.teleop: operators and devices;
sherlearn.policies: checkpoints, inference only; sherlearn.agents: the one registry of both) ->
sherlearn.safety (the only way to a robot) -> sherlearn.robot (the backend protocol, the control
loop, the one episode runner; the MuJoCo pair in robot.sim, the real one in robot.ros) under
sherlearn.env (one environment over any backend, make_env) -> sherlearn.record (datasets, logs)
-> sherlearn.train -> a policy -> sherlearn.evaluate, sherlearn.metrics, sherlearn.report. The
limits and the control rate are stated once, in sherlearn.params.

Importing it registers ``sherlearn/VesselFollowing-v0`` (and ``-v1``, the generated layouts
of :mod:`sherlearn.env.task_v1`) with gymnasium: at once if gymnasium
is already imported, else the moment gymnasium's registry is (an import hook that registers
the id by its entry-point string and removes itself), so ::

    import gymnasium as gym
    import sherlearn
    env = gym.make("sherlearn/VesselFollowing-v0")

works in either import order, and a process that never imports gymnasium pays nothing.
"""

from __future__ import annotations

import sys
from importlib.machinery import ModuleSpec
from types import ModuleType

__version__ = "0.1.0"

_REGISTRY_MODULE = "gymnasium.envs.registration"


def _register() -> None:
    import sherlearn.env  # noqa: F401 - registers the ids (an entry-point string: nothing loads)


class _RegisterWhenGymnasiumLoads:
    """A ``sys.meta_path`` finder (importlib.abc.MetaPathFinder's protocol; that module costs
    ~0.1 s to import) that finds nothing itself: it removes itself, lets the other finders find
    gymnasium's registry module and runs :func:`_register` right after that module has run."""

    def find_spec(self, fullname: str, path: object = None, target: ModuleType | None = None
                  ) -> ModuleSpec | None:
        if fullname != _REGISTRY_MODULE:
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec: ModuleSpec | None = None
        for finder in sys.meta_path:  # the finders after this one, as the import would ask them
            find = getattr(finder, "find_spec", None)
            spec = find(fullname, path, target) if find is not None else None
            if spec is not None:
                break
        loader = spec.loader if spec is not None else None
        exec_module = getattr(loader, "exec_module", None)
        if spec is None or loader is None or exec_module is None:
            return spec

        def exec_then_register(module: ModuleType) -> None:
            exec_module(module)
            _register()

        setattr(loader, "exec_module", exec_then_register)  # noqa: B010 - this loader only
        return spec


if _REGISTRY_MODULE in sys.modules:
    _register()
elif not any(isinstance(f, _RegisterWhenGymnasiumLoads) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterWhenGymnasiumLoads())
