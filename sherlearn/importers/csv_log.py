"""CSV logs -> episodes, through a column map. One CSV file is one episode.

A column map says which CSV column fills which element of which dataset feature, and with what
scale to SI. It is a YAML or JSON file (``sherlearn import --column-map MAP``)::

    # my_layout.yaml: every key but `features` is optional
    delimiter: ","
    header_prefix: ""            # the header line starts with this (SHER logs: "# "); stripped
    extra_fields: 0              # rows may carry this many unnamed fields after the named ones
    time: {column: t, scale: 1.0}            # seconds; gives the measured rate and duration
    task: "follow the vessels"               # default: from the file name
    arms: [right]                            # the arms the log holds (goes in the condition)
    features:
      observation.sclera_force:
        right_Fx: {column: Fx_mN, scale: 0.001}   # value = column * scale + offset
        right_Fy: {column: Fy_mN, scale: 0.001}
      observation.state:
        right_x: {column: X_mm, scale: 0.001}
    norm_checks:                 # optional: a norm column that must equal hypot of others
      - {norm: Fs_mN, of: [Fx_mN, Fy_mN], tol: 0.01}

Feature keys and element names are those of :mod:`sherlearn.features` (a wrong one is an error
that lists the valid names); elements a map leaves out are NaN. ``sherlearn import
--print-column-map`` prints the built-in SHER map below as a starting point.

The SHER robot log (``../shared/data/sher_robot_logs``, JHU, 2017), and what we assume:

- ``TipForce_mN_2``, ``TipForce_mN_3`` are the sclera force's F_x, F_y in the tool frame [mN]:
  in all nine logs ``ScleraForceNorm_mN`` equals their hypot to 1e-7 mN in every row (a norm
  check in the map keeps it so). ``TipForce_mN_0``, ``_1`` are the tip's F_x, F_y [mN]
  (``TipForceNorm_mN`` is close to, not exactly, their hypot); the tip's F_z is not logged (NaN).
- ``RobotPosition0..2``: the X, Y, Z stages [mm]; ``RobotPosition3..4``: yaw and pitch in
  **radians**, not degrees: they span 0.3-0.4 units per trial while the stages travel 16-24 mm,
  i.e. 17-23 degrees for a tool pivoting about a port ~0.1 m from its stages (as degrees it would
  be a fraction of a degree). ``RobotPosition5`` is always 0 (SHER has no roll): unused.
- ``RobotVelocity0..4``: the same joints' velocities [mm/s, rad/s].
- ``HandleForcesN0..5``: handle force [N] and torque [N m, assumed] (cooperative input).
- ``Pedal1``: the foot pedal, 0-94 in these logs, taken as percent of full press (/100).
- ``TimeStamp``: Unix seconds; rows come at ~197.5 Hz (5.06 ms). Rows are taken one per frame.
- The rows carry 49 fields for 47 header names. Aligned from the left, which puts ``Pedal0`` and
  ``Pedal1`` on the 0.00 / 0-94 fields; the two trailing fields are unnamed and unused.
- The logs hold one robot (the dominant, right tool): the left arm, the tool pose, the insertion
  depth, the nominal command (``action``) and the safety layer's features are NaN.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError, DatasetError, parse_error
from sherlearn.importers.frames import Episode, blank, element_index

SHER_ROBOT_LOG: dict[str, Any] = {
    "name": "sher_robot_log",
    "delimiter": ",",
    "header_prefix": "# ",
    "extra_fields": 2,
    "time": {"column": "TimeStamp", "scale": 1.0},
    "arms": ["right"],
    "features": {
        "observation.sclera_force": {
            "right_Fx": {"column": "TipForce_mN_2", "scale": 1e-3},
            "right_Fy": {"column": "TipForce_mN_3", "scale": 1e-3},
        },
        "observation.tip_force": {
            "right_Ftx": {"column": "TipForce_mN_0", "scale": 1e-3},
            "right_Fty": {"column": "TipForce_mN_1", "scale": 1e-3},
        },
        "observation.state": {
            "right_x": {"column": "RobotPosition0", "scale": 1e-3},
            "right_y": {"column": "RobotPosition1", "scale": 1e-3},
            "right_z": {"column": "RobotPosition2", "scale": 1e-3},
            "right_yaw": {"column": "RobotPosition3"},
            "right_pitch": {"column": "RobotPosition4"},
        },
        "observation.joint_velocity": {
            "right_x_vel": {"column": "RobotVelocity0", "scale": 1e-3},
            "right_y_vel": {"column": "RobotVelocity1", "scale": 1e-3},
            "right_z_vel": {"column": "RobotVelocity2", "scale": 1e-3},
            "right_yaw_vel": {"column": "RobotVelocity3"},
            "right_pitch_vel": {"column": "RobotVelocity4"},
        },
        "observation.handle_wrench": {
            f"right_{n}": {"column": f"HandleForcesN{i}"}
            for i, n in enumerate(("fx", "fy", "fz", "tx", "ty", "tz"))
        },
        "observation.pedal": {"right_pedal": {"column": "Pedal1", "scale": 0.01}},
    },
    "norm_checks": [{"norm": "ScleraForceNorm_mN", "of": ["TipForce_mN_2", "TipForce_mN_3"],
                     "tol": 0.01}],
}
_SHER_NAME = re.compile(r"^(\d{4}-\d\d-\d\d-\d\d-\d\d-\d\d)-(.+?)-(Ch-\d+)-RobotLog$")


@dataclass(frozen=True)
class Column:
    column: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class ColumnMap:
    """A validated column map (see the module docstring)."""

    features: dict[str, dict[str, Column]]
    name: str = "column_map"
    delimiter: str = ","
    header_prefix: str = ""
    extra_fields: int = 0
    time: Column | None = None
    task: str | None = None
    arms: tuple[str, ...] = ("right",)
    norm_checks: tuple[dict[str, Any], ...] = field(default_factory=tuple)

    @classmethod
    def from_dict(cls, raw: Any, where: str = "column map") -> ColumnMap:
        if not isinstance(raw, dict) or not isinstance(raw.get("features"), dict):
            raise ConfigError(f"{where}: needs a `features:` mapping (feature -> element -> "
                              "column); see `sherlearn import --print-column-map`")
        known = {"name", "delimiter", "header_prefix", "extra_fields", "time", "task", "arms",
                 "features", "norm_checks"}
        if unknown := sorted(map(str, set(raw) - known)):
            raise ConfigError(f"{where}: unknown keys {', '.join(unknown)}; known: "
                              f"{', '.join(sorted(known))}")
        feats: dict[str, dict[str, Column]] = {}
        for key, elems in raw["features"].items():
            if not isinstance(elems, dict):
                raise ConfigError(f"{where}: features.{key} must map element names to columns")
            feats[key] = {}
            for name, spec in elems.items():
                element_index(key, name)  # raises with the valid names
                feats[key][name] = _column(spec, f"{where}: features.{key}.{name}")
        extra = raw.get("extra_fields", 0)
        if not isinstance(extra, int) or extra < 0:
            raise ConfigError(f"{where}: extra_fields must be an integer >= 0")
        arms = tuple(raw.get("arms", ("right",)))
        if not set(arms) <= {"right", "left"}:
            raise ConfigError(f"{where}: arms must be among right, left; got {list(arms)}")
        return cls(
            features=feats, name=str(raw.get("name", "column_map")),
            delimiter=str(raw.get("delimiter", ",")),
            header_prefix=str(raw.get("header_prefix", "")), extra_fields=extra,
            time=_column(raw["time"], f"{where}: time") if raw.get("time") else None,
            task=raw.get("task"), arms=arms,
            norm_checks=tuple(raw.get("norm_checks", ())),
        )

    def columns(self) -> list[str]:
        cols = [c.column for elems in self.features.values() for c in elems.values()]
        if self.time is not None:
            cols.append(self.time.column)
        for chk in self.norm_checks:
            cols += [chk["norm"], *chk["of"]]
        return list(dict.fromkeys(cols))


def _column(spec: Any, where: str) -> Column:
    if isinstance(spec, str):
        return Column(spec)
    if isinstance(spec, dict) and isinstance(spec.get("column"), str):
        try:
            return Column(spec["column"], float(spec.get("scale", 1.0)),
                          float(spec.get("offset", 0.0)))
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: scale and offset must be numbers") from None
    raise ConfigError(f"{where}: give a column name or {{column: NAME, scale: K, offset: B}}")


def load_column_map(path: str | Path) -> ColumnMap:
    """Read a column map from YAML (``.yaml``/``.yml``) or JSON."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"cannot read column map {path}: {err.strerror}") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            raw = yaml.safe_load(text)
        else:
            raw = json.loads(text)
    except Exception as err:  # noqa: BLE001 - yaml and json raise different trees
        raise ConfigError(f"column map does not parse: {parse_error(path, err)}") from None
    return ColumnMap.from_dict(raw, str(path))


def sher_robot_log_map() -> ColumnMap:
    return ColumnMap.from_dict(SHER_ROBOT_LOG, "the built-in SHER robot-log map")


def sniff_header(path: Path) -> str:
    """The first non-empty line of a text file ('' if none)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.strip():
                    return line.rstrip("\r\n")
    except OSError as err:
        raise DatasetError(f"{path}: cannot read ({err.strerror})") from None
    return ""


def is_sher_robot_log(path: Path) -> bool:
    head = sniff_header(path)
    return head.startswith("# ") and "ScleraForceNorm_mN" in head and "RobotPosition0" in head


def read_csv(path: str | Path, cmap: ColumnMap) -> Episode:
    """One CSV file -> one :class:`Episode`. DatasetError naming the file and line on bad rows."""
    path = Path(path)
    names, rows, first_line = _read_rows(path, cmap)
    index = {n: i for i, n in enumerate(names)}
    if missing := [c for c in cmap.columns() if c not in index]:
        raise DatasetError(f"{path}:{first_line - 1}: the header has no column "
                           f"{', '.join(missing)} (it has: {', '.join(names)})")
    by_col = _numbers(path, rows, index, cmap.columns())
    _check_norms(path, rows, by_col, cmap)
    frames = blank(len(rows))
    for key, elems in cmap.features.items():
        for name, spec in elems.items():
            frames[key][:, element_index(key, name)] = by_col[spec.column] * spec.scale + spec.offset
    condition: dict[str, Any] = {"source": cmap.name, "file": path.name, "rows": len(rows),
                                 "arms": list(cmap.arms)}
    rate = _timing(path, rows, by_col, cmap, condition)
    task = cmap.task or _task_from_name(path, condition)
    return Episode(frames, task, condition, rate)


def _numbers(path: Path, rows: list[tuple[int, list[str]]], index: dict[str, int],
             wanted: list[str]) -> dict[str, NDArray[np.float64]]:
    """Column name -> its values (float), for the ``wanted`` columns."""
    data = np.empty((len(rows), len(wanted)))
    for r, (lineno, fields) in enumerate(rows):
        for c, col in enumerate(wanted):
            text = fields[index[col]].strip()
            try:
                data[r, c] = float(text)
            except ValueError:
                raise DatasetError(f"{path}:{lineno}: column {col!r} (field {index[col] + 1}) "
                                   f"is {text!r}, not a number") from None
    return {name: data[:, i] for i, name in enumerate(wanted)}


def _check_norms(path: Path, rows: list[tuple[int, list[str]]],
                 by_col: dict[str, NDArray[np.float64]], cmap: ColumnMap) -> None:
    """The map's norm checks: DatasetError where a norm column is not the hypot of others."""
    for chk in cmap.norm_checks:
        err = np.abs(np.hypot(*(by_col[c] for c in chk["of"])) - by_col[chk["norm"]])
        if err.size and float(err.max()) > float(chk.get("tol", 1e-6)):
            bad = int(np.argmax(err))
            raise DatasetError(
                f"{path}:{rows[bad][0]}: {chk['norm']} is not the norm of "
                f"{' and '.join(chk['of'])} (off by {err[bad]:.3g}): this file does not have "
                f"the layout of map {cmap.name!r}")


def _timing(path: Path, rows: list[tuple[int, list[str]]], by_col: dict[str, NDArray[np.float64]],
            cmap: ColumnMap, condition: dict[str, Any]) -> float | None:
    """The rows' measured rate [Hz] (None without a time column, or with one row); the start
    time and duration go in ``condition``."""
    if cmap.time is None:
        return None
    t = by_col[cmap.time.column] * cmap.time.scale
    dt = np.diff(t)
    if dt.size and not np.all(dt > 0):
        k = int(np.argmax(dt <= 0)) + 1
        raise DatasetError(f"{path}:{rows[k][0]}: time column {cmap.time.column!r} does not "
                           "increase")
    if not dt.size:
        return None
    rate = float(1.0 / np.median(dt))
    condition.update(start_time_s=float(t[0]), duration_s=float(t[-1] - t[0]),
                     rate_hz=round(rate, 3))
    return rate


def _read_rows(path: Path, cmap: ColumnMap) -> tuple[list[str], list[tuple[int, list[str]]], int]:
    try:
        fh = open(path, encoding="utf-8", newline="")
    except OSError as err:
        raise DatasetError(f"{path}: cannot read ({err.strerror})") from None
    rows: list[tuple[int, list[str]]] = []
    names: list[str] = []
    header_line = 0
    with fh:
        lines = enumerate(fh, start=1)
        for lineno, line in lines:
            if line.strip():
                header_line = lineno
                if cmap.header_prefix and not line.startswith(cmap.header_prefix):
                    raise DatasetError(f"{path}:{lineno}: expected a header line starting with "
                                       f"{cmap.header_prefix!r} (map {cmap.name!r})")
                names = [n.strip() for n in
                         line[len(cmap.header_prefix):].rstrip("\r\n").split(cmap.delimiter)]
                break
        if not names:
            raise DatasetError(f"{path}: empty file: no header line")
        want = len(names) + cmap.extra_fields
        for lineno, line in lines:
            text = line.rstrip("\r\n")
            if not text.strip():
                continue
            fields = text.split(cmap.delimiter)
            if len(fields) != want:
                hint = (" (the file looks truncated)" if len(fields) < want and
                        not line.endswith("\n") else "")
                raise DatasetError(f"{path}:{lineno}: expected {want} fields ({len(names)} named "
                                   f"in the header{f' + {cmap.extra_fields} unnamed' if cmap.extra_fields else ''}),"
                                   f" got {len(fields)}{hint}")
            rows.append((lineno, fields))
    if not rows:
        raise DatasetError(f"{path}:{header_line}: a header but no data rows")
    return names, rows, header_line + 1


def _task_from_name(path: Path, condition: dict[str, Any]) -> str:
    m = _SHER_NAME.match(path.stem)
    if m:
        condition.update(recorded=m.group(1), channel=m.group(3),
                         task_name=m.group(2).replace("_", " "))
        return m.group(2).replace("_", " ")
    return path.stem

