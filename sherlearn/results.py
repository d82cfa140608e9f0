"""Eval outputs on disk, read and written in one place (layer 6: evaluate writes them, report
reads them, neither imports the other).

    DIR/metrics.json                  write_metrics / read_metrics
    DIR/traces/episode_XXXX.npz       save_trace / load_trace (``a.b`` keys stored as ``a__b``)
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

METRICS_FILE = "metrics.json"
TRACES_DIR = "traces"
TRACE_KEYS = ("observation.sclera_force", "safety.desired_force", "safety.afc_active",
              "observation.tip_force", "safety.barrier_active", "safety.guards",
              "safety.correction")
"""The per-tick columns a trace keeps beside ``time_s`` (for the force-trace figures, and the
safety layer's activity pooled over an eval's ticks: sherlearn.metrics.safe_by_itself)."""


def trace_path(output: Path, index: int) -> Path:
    return output / TRACES_DIR / f"episode_{index:04d}.npz"


def save_trace(path: Path, trace: Mapping[str, NDArray[np.floating]]) -> Path:
    """Write one episode's trace (compressed npz; dots in keys become ``__``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {k.replace(".", "__"): v for k, v in trace.items()}
    np.savez_compressed(path, **arrays)
    return path


def load_trace(path: Path) -> dict[str, NDArray[np.float32]]:
    """One episode's trace as written by :func:`save_trace`."""
    with np.load(path) as z:
        return {k.replace("__", "."): z[k] for k in z.files}


def write_metrics(output: Path, doc: Mapping[str, Any]) -> Path:
    """Write ``output/metrics.json`` (strict JSON: no NaN)."""
    output.mkdir(parents=True, exist_ok=True)
    path = output / METRICS_FILE
    path.write_text(json.dumps(doc, indent=2, allow_nan=False))
    return path


def read_metrics(output: Path) -> dict[str, Any]:
    """``output/metrics.json`` (or the file itself) as a dict."""
    path = output / METRICS_FILE if output.is_dir() else output
    doc: dict[str, Any] = json.loads(path.read_text())
    return doc
