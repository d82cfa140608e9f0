"""The real SHER data (``../shared/data``, README there) as :class:`~sherlearn.calibration.stats.Trace`s.

- ``sher_robot_logs/*.csv``: nine single-arm cooperative trials without force control (JHU,
  2017), read with sherlearn's own importer (:func:`sherlearn.importers.csv_log.read_csv`, the
  built-in SHER robot-log map: it aligns the misaligned columns past ``RobotPosition`` and checks
  that ``ScleraForceNorm_mN`` is the norm of the two sclera components). The force is that norm;
  time is the log's own TimeStamp; these logs hold no insertion depth, so the trace's depth is
  the Z stage, sign flipped (``-RobotPosition2``): an affine stand-in (the stage is tilted from
  the shaft), which leaves Pearson's r unchanged as far as the stage moves along the shaft.
- ``sher_force_log/smoothed001.csv``: ``Fs`` sclera force [mN] and ``Depth`` [mm], 5 ms a
  sample (the authors' code): the source of the force-depth relation.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sherlearn.calibration.stats import IN_EYE_N, Trace, lowpass

ROBOT_LOGS = "sher_robot_logs"
FORCE_LOG = "sher_force_log/smoothed001.csv"
FORCE_LOG_DT_S = 0.005
"""5 ms per sample of smoothed001.csv (its authors' code)."""
DATA_ENV = "SHERLEARN_DATA"
"""Environment variable naming the data folder (default: ``../shared/data`` beside the repo)."""


def default_data_dir() -> Path:
    """``$SHERLEARN_DATA``, else ``../shared/data`` relative to the repository (and the cwd)."""
    if os.environ.get(DATA_ENV):
        return Path(os.environ[DATA_ENV])
    repo = Path(__file__).resolve().parents[2]
    for cand in (repo.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"):
        if cand.is_dir():
            return cand
    return repo.parent / "shared" / "data"


def robot_log_paths(data_dir: Path | None = None) -> list[Path]:
    return sorted(((data_dir or default_data_dir()) / ROBOT_LOGS).glob("*.csv"))


def read_robot_log(path: Path) -> Trace:
    """One robot log -> its trace (force norm [N], time [s] from 0, depth proxy -Z [m])."""
    from sherlearn.features import state_index
    from sherlearn.importers.csv_log import read_csv, sher_robot_log_map

    ep = read_csv(path, sher_robot_log_map())
    f = ep.frames["observation.sclera_force"].astype(float)
    force = np.hypot(f[:, 0], f[:, 1])
    z = ep.frames["observation.state"][:, state_index("right_z")].astype(float)
    # rows come at a steady ~197.5 Hz (the importer measures it from TimeStamp)
    time_s = np.arange(len(force), dtype=float) / (ep.rate_hz or 197.5)
    return Trace(time_s, force, -z, label=str(ep.condition.get("channel", path.stem)))


def read_robot_logs(data_dir: Path | None = None) -> list[Trace]:
    return [read_robot_log(p) for p in robot_log_paths(data_dir)]


def read_force_log(data_dir: Path | None = None) -> Trace | None:
    """smoothed001.csv as one trace (None where absent)."""
    path = (data_dir or default_data_dir()) / FORCE_LOG
    if not path.is_file():
        return None
    d = np.genfromtxt(path, delimiter=",", names=True)
    time_s = np.arange(len(d), dtype=float) * FORCE_LOG_DT_S
    return Trace(time_s, np.asarray(d["Fs"], dtype=float) * 1e-3,
                 np.asarray(d["Depth"], dtype=float) * 1e-3, label="smoothed001")


def depth_bins(tr: Trace, edges_m: tuple[float, ...] = (0.004, 0.008, 0.012, 0.016, 0.020,
                                                        0.024, 0.028)) -> list[dict[str, float]]:
    """Mean in-eye low-passed force per depth bin: [{lo_mm, hi_mm, force_mN, n}]."""
    if tr.depth_m is None:
        return []
    f = lowpass(tr.time_s, tr.force_n)
    m = f > IN_EYE_N
    out = []
    for lo, hi in zip(edges_m[:-1], edges_m[1:], strict=True):
        k = m & (tr.depth_m >= lo) & (tr.depth_m < hi)
        out.append({"lo_mm": lo * 1e3, "hi_mm": hi * 1e3, "n": int(k.sum()),
                    "force_mN": float(f[k].mean() * 1e3) if k.any() else float("nan")})
    return out
