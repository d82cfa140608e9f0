"""The surgical plant's physics steps of one control tick in one compiled call.

On the surgical plant the port's forces change every physics step (:func:`kernel.port_forces`),
so a tick is ``substeps`` alternations of that kernel and ``mj_step``. From Python that is 2 x 10
calls a tick; each numba dispatch unboxes nine arrays (~1.5 us). :func:`fused_substeps` runs the
same alternation inside one numba function that calls MuJoCo's C ``mj_step`` through ctypes on
the same ``mjModel``/``mjData`` (their ``_address``), from the very library the Python bindings
loaded: the same arithmetic in the same order, so the states are bit-identical to the Python loop
(tests/test_port_model.py pins it). Where the library or the pointers are not to be had, the
caller keeps the Python loop (:func:`fused_substeps` returns None).

    benchmarks/closed_loop.py   ticks/s of v1 with this and with the Python loop, in turns
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
from collections.abc import Callable
from typing import Any

import mujoco
import numba

from sherlearn.robot.sim.kernel import port_forces


def _mj_step() -> Any | None:
    """MuJoCo's ``mj_step`` from the shared library the bindings loaded, or None."""
    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    if not found:
        return None
    try:
        fn = ctypes.CDLL(found[0]).mj_step
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    fn.restype = None
    return fn


@functools.cache
def fused_substeps() -> Callable[..., None] | None:
    """``run(model_ptr, data_ptr, n, *port_args)``: ``n`` times port forces then ``mj_step``,
    compiled once per process (not cached on disk: it holds a C function pointer); None
    without the library."""
    step = _mj_step()
    if step is None:
        return None

    @numba.njit
    def run(m: int, d: int, n: int, qpos: Any, qfrc: Any, port_q: Any, port_d: Any,
            ins_q: Any, ins_d: Any, k: Any, state: Any, force: Any) -> None:  # pragma: no cover
        for _ in range(n):
            port_forces(qpos, qfrc, port_q, port_d, ins_q, ins_d, k, state, force)
            step(m, d)

    compiled: Callable[..., None] = run
    return compiled
