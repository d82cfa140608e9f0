"""``sherlearn view``: lerobot's dataset viewer, with the sclera forces and the safety layer.

    lerobot's visualize_dataset (lerobot-dataset-viz: camera images, observation.state, action)
      -> on the same rerun recording, the same timelines (frame_index, timestamp):
         |F_s| per arm [mN] with the AFC threshold (100 mN) and safe limit (120 mN) lines
         (``params.AFC_THRESHOLD_N``, ``params.SCLERA_LIMIT_N``),
         every other feature of the dataset (FBG forces, tool poses, safety.*) by element name
      -> lerobot's views + sherlearn's, one blueprint; saved as .rrd or shown in the viewer

lerobot's viewer plots ``observation.state`` and ``action`` only (its ``visualize_dataset`` and
its Foxglove playback both), so a sherlearn dataset's forces never reach it; this command runs
lerobot's own viewer unchanged and adds them to its recording. Needs rerun (``lerobot[viz]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.params import AFC_THRESHOLD_N, SCLERA_LIMIT_N

THRESHOLD_MN = AFC_THRESHOLD_N * 1e3  # T_s, the AFC activation threshold (DESIGN.md section 2)
LIMIT_MN = SCLERA_LIMIT_N * 1e3  # the safe limit
SCLERA = "sclera_force_mN"
"""Entity of the |F_s| plot: ``sclera_force_mN/right``, ``/left``, and the two lines."""
SHOWN_BY_LEROBOT = ("observation.state", "action")


@dataclass(frozen=True)
class ViewResult:
    rrd: Path | None
    series: tuple[str, ...]  # the entity paths sherlearn added


def _require_rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise ConfigError("sherlearn view needs rerun: pip install 'lerobot[viz]==0.6.1' "
                          "(rerun-sdk)") from None
    return rr


def extra_series(frames: dict[str, NDArray[np.float32]], features: dict[str, Any]
                 ) -> dict[str, tuple[NDArray[np.float64], list[str]]]:
    """Entity path -> ((T, k) values, k series names): what sherlearn adds to lerobot's view.

    ``frames`` holds the episode's columns by feature key ((T, dim) each).
    """
    out: dict[str, tuple[NDArray[np.float64], list[str]]] = {}
    fs = frames.get("observation.sclera_force")
    if fs is not None:
        n = len(fs)
        mn = np.asarray(fs, dtype=float) * 1e3
        out[f"{SCLERA}/right"] = (np.hypot(mn[:, 0], mn[:, 1])[:, None], ["right |F_s|"])
        out[f"{SCLERA}/left"] = (np.hypot(mn[:, 2], mn[:, 3])[:, None], ["left |F_s|"])
        out[f"{SCLERA}/threshold"] = (np.full((n, 1), THRESHOLD_MN),
                                      [f"{THRESHOLD_MN:g} mN AFC threshold"])
        out[f"{SCLERA}/limit"] = (np.full((n, 1), LIMIT_MN), [f"{LIMIT_MN:g} mN safe limit"])
    from sherlearn.features import FEATURE_BY_KEY

    for key, arr in frames.items():
        feat = FEATURE_BY_KEY.get(key)
        if key in SHOWN_BY_LEROBOT or getattr(feat, "copy_of", None) is not None:
            continue  # shown by lerobot, or the same values as another feature
        names = features.get(key, {}).get("names")
        vals = np.asarray(arr, dtype=float).reshape(len(arr), -1)
        if not (isinstance(names, list) and len(names) == vals.shape[1]):
            names = [f"{key}_{i}" for i in range(vals.shape[1])]
        out[key] = (vals, [str(n) for n in names])
    return out


def _views(series: dict[str, tuple[NDArray[np.float64], list[str]]]) -> list[Any]:
    import rerun.blueprint as rrb

    views = []
    if f"{SCLERA}/right" in series:
        views.append(rrb.TimeSeriesView(origin=SCLERA, name="sclera force |F_s| [mN]"))
    views += [rrb.TimeSeriesView(origin=k, name=k) for k in series
              if not k.startswith(SCLERA + "/")]
    return views


def view_episode(root: str | Path, episode: int, repo_id: str | None = None,
                 save_dir: str | Path | None = None, batch_size: int = 32) -> ViewResult:
    """Show (or with ``save_dir``, save as ``.rrd``) one episode: lerobot's viewer plus
    sherlearn's series. Returns the .rrd path (None when shown) and the added entities."""
    from sherlearn.record.dataset import load_dataset

    root = Path(root)
    probe = load_dataset(root)
    if not 0 <= episode < probe.num_episodes:
        raise ConfigError(f"--episode {episode} is not in {root}: it holds episodes "
                          f"0..{probe.num_episodes - 1}")
    rr = _require_rerun()
    import rerun.blueprint as rrb
    from lerobot.datasets import LeRobotDataset
    from lerobot.scripts import lerobot_dataset_viz as lviz

    ds = LeRobotDataset(repo_id or probe.repo_id, root=root, episodes=[episode])
    rrd = lviz.visualize_dataset(ds, episode, batch_size=batch_size, num_workers=0,
                                 mode="local", save=save_dir is not None,
                                 output_dir=Path(save_dir) if save_dir is not None else None)
    # lerobot's recording is still the global one: add to it on lerobot's own timelines
    table = ds.hf_dataset.with_format("numpy")
    keys = [k for k, f in ds.features.items() if f.get("dtype") == "float32"
            and k not in ("timestamp",)]
    frames = {k: np.stack(table[k]) for k in keys}
    order = np.argsort(np.asarray(table["frame_index"]))
    frames = {k: v[order] for k, v in frames.items()}
    stamps = np.asarray(table["timestamp"], dtype=float)[order]
    series = extra_series(frames, ds.features)
    times = [rr.TimeColumn("frame_index", sequence=np.arange(len(stamps))),
             rr.TimeColumn("timestamp", timestamp=stamps)]
    for path, (vals, names) in series.items():
        rr.log(path, rr.SeriesLines(names=names), static=True)
        rr.send_columns(path, indexes=times,
                        columns=rr.Scalars.columns(scalars=vals.astype(np.float64)))
    lerobot_views = list(lviz.build_blueprint_from_dataset(ds).root_container.contents)
    rr.send_blueprint(rrb.Blueprint(rrb.Grid(*lerobot_views, *_views(series))))
    rec = rr.get_global_data_recording()
    if rec is not None:
        rec.flush()
    if save_dir is not None:
        rr.disconnect()
    return ViewResult(Path(rrd) if rrd is not None else None, tuple(series))


def read_rrd_series(path: str | Path, entities: Sequence[str] | None = None
                    ) -> dict[str, dict[str, NDArray[np.float64]]]:
    """Scalar series of an .rrd by entity path: ``{"values": (T, k), "frame_index": (T,)}``
    (for tests and scripts: what a saved view holds)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    _require_rerun()
    from rerun.experimental import RrdReader

    out: dict[str, dict[str, list[Any]]] = {}
    for chunk in RrdReader(str(path)).store().stream():
        ent = str(chunk.entity_path).lstrip("/")
        if chunk.is_static or (entities is not None and ent not in entities):
            continue
        batch = chunk.to_record_batch()
        cols = {f.name: batch.column(i) for i, f in enumerate(batch.schema)}
        scal = next((c for n, c in cols.items() if n.endswith("Scalars:scalars")), None)
        if scal is None or "frame_index" not in cols:
            continue
        flat = pc.list_flatten(scal) if isinstance(scal.type, (pa.ListType, pa.LargeListType,
                                                                pa.FixedSizeListType)) else scal
        vals = np.asarray(flat.to_numpy(zero_copy_only=False), dtype=float).reshape(
            batch.num_rows, -1)
        slot = out.setdefault(ent, {"values": [], "frame_index": []})
        slot["values"].append(vals)
        slot["frame_index"].append(np.asarray(cols["frame_index"].to_numpy(), dtype=float))
    res = {}
    for ent, slot in out.items():
        fi = np.concatenate(slot["frame_index"])
        order = np.argsort(fi, kind="stable")
        res[ent] = {"values": np.concatenate(slot["values"])[order], "frame_index": fi[order]}
    return res


def read_rrd_views(path: str | Path) -> dict[str, str]:
    """View name -> origin entity, from the blueprint an .rrd holds."""
    _require_rerun()
    from rerun.experimental import RrdReader

    reader = RrdReader(str(path))
    views: dict[str, str] = {}
    for entry in reader.blueprints():
        for chunk in reader.store(store=entry).stream():
            d = chunk.to_record_batch().to_pydict()
            names = d.get("ViewBlueprint:display_name")
            origins = d.get("ViewBlueprint:space_origin")
            if names and origins:
                views[str(names[0][0])] = str(origins[0][0])
    return views
