"""What a sherlearn dataset holds: its features, its names and defaults, and how a dataset on
disk is compared with the features asked for (``--resume``, ``sherlearn convert``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sherlearn.features import (
    LEGACY_STATE_DIM,
    OPTIONAL,
    STATE_NAMES,
    VISION_FEATURE,
    lerobot_features,
)

SIDECAR = "meta/sherlearn.json"
SIDECAR_FORMAT = 1
DEFAULT_REPO_ID = "sherlearn/demos"
DEFAULT_ROBOT_TYPE = "sher_pair"
MICROSCOPE_KEY = "observation.images.microscope"
CONDITION_KEY = "sherlearn.condition"
"""A string feature that :meth:`EpisodeWriter.create` adds: each frame holds its episode's
condition as JSON (the same text on every frame, written at save time). lerobot's edit tools
(``lerobot-edit-dataset`` delete, split, merge) keep data columns with their episodes and drop
``meta/sherlearn.json``, so this is where ``sherlearn report`` finds conditions after an edit;
lerobot's policies ignore the column (not an ``observation.*`` or ``action`` key) and its stats
skip strings."""
CONDITION_FEATURE: Mapping[str, Any] = {"dtype": "string", "shape": (1,), "names": None}
LEROBOT_DEFAULT_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
#: ``data_files_size_in_mb`` of state-only datasets: below any file's size, so lerobot's rotation
#: rule (``size + expected >= limit``) puts every episode in files of its own.
ONE_FILE_PER_EPISODE_MB = 1e-6
RESUMABLE_WITHOUT: frozenset[str] = OPTIONAL | {VISION_FEATURE.key}
"""Features a dataset recorded before them may lack: ``--resume`` goes on without them there
(:data:`sherlearn.features.OPTIONAL`, and ``observation.vision``, which the environment's vision
step adds: v0 datasets and those from before it have none)."""


def dataset_features(use_video: bool = False, video_size: tuple[int, int] = (480, 480),
                     vision: bool = False) -> dict[str, dict[str, Any]]:
    """The ``features`` of a sherlearn dataset: the state features, plus the microscope video.

    Args:
        use_video: add ``observation.images.microscope`` (dtype ``video``).
        video_size: (height, width) of the microscope image [px].
        vision: add ``observation.vision`` (:data:`sherlearn.features.VISION_FEATURE`: the
            environment's vision step, where its observation has it).
    """
    feats = lerobot_features()
    if vision:
        feats[VISION_FEATURE.key] = VISION_FEATURE.lerobot()
    if use_video:
        h, w = video_size
        feats[MICROSCOPE_KEY] = {"dtype": "video", "shape": (h, w, 3),
                                 "names": ["height", "width", "channels"]}
    return feats


def state_only(features: Mapping[str, Mapping[str, Any]]) -> bool:
    """No image or video feature."""
    return not any(ft["dtype"] in ("image", "video") for ft in features.values())


STATE_KEY = "observation.state"


def legacy_state(features: Mapping[str, Mapping[str, Any]]) -> bool:
    """The dataset's ``observation.state`` is the one from before the sclera force was appended
    to it (:data:`sherlearn.features.LEGACY_STATE_DIM` elements, today's first ones, by name):
    ``--resume`` goes on writing that prefix."""
    ft = features.get(STATE_KEY)
    if ft is None:
        return False
    _, shape, names = _norm_feature(ft)
    return shape == (LEGACY_STATE_DIM,) and (names is None
                                            or names == STATE_NAMES[:LEGACY_STATE_DIM])


def legacy_state_feature() -> dict[str, Any]:
    return {"dtype": "float32", "shape": (LEGACY_STATE_DIM,),
            "names": list(STATE_NAMES[:LEGACY_STATE_DIM])}


def without(feats: Mapping[str, Any], key: str) -> dict[str, Any]:
    return {k: v for k, v in feats.items() if k != key}


def _norm_feature(ft: Mapping[str, Any]) -> tuple[str, tuple[int, ...], tuple[str, ...] | None]:
    names = ft.get("names")
    if isinstance(names, Mapping):  # lerobot allows {"motors": [...]}
        names = [n for v in names.values() for n in v]
    return (str(ft["dtype"]), tuple(int(s) for s in ft["shape"]),
            tuple(names) if names is not None else None)


def feature_mismatch(have: Mapping[str, Mapping[str, Any]],
                     want: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Human-readable differences between a dataset's features and the ones asked for."""
    have = {k: v for k, v in have.items() if k not in LEROBOT_DEFAULT_KEYS}
    want = {k: v for k, v in want.items() if k not in LEROBOT_DEFAULT_KEYS}
    out = []
    if missing := sorted(set(want) - set(have)):
        out.append(f"not in the dataset: {', '.join(missing)}")
    if extra := sorted(set(have) - set(want)):
        out.append(f"only in the dataset: {', '.join(extra)}")
    for key in sorted(set(have) & set(want)):
        (hd, hs, hn), (wd, ws, wn) = _norm_feature(have[key]), _norm_feature(want[key])
        if hd != wd:
            out.append(f"{key} dtype: dataset {hd}, asked {wd}")
        if hs != ws:
            out.append(f"{key} shape: dataset {hs}, asked {ws}")
        elif hn is not None and wn is not None and hn != wn:
            out.append(f"{key} names differ")
    return out


def resume_problems(info: Mapping[str, Any], fps: int, robot_type: str,
                    features: Mapping[str, Mapping[str, Any]] | None) -> list[str]:
    """Why the dataset of ``info`` (its info.json) cannot take episodes of ``fps``,
    ``robot_type`` and ``features`` (default: :func:`dataset_features`); empty: it can."""
    want = features if features is not None else dataset_features()
    # features added since the dataset was recorded, derived or report-only: its new
    # episodes go on without them (every other difference is refused)
    want = {k: v for k, v in want.items()
            if k in info["features"] or k not in RESUMABLE_WITHOUT}
    if legacy_state(info["features"]) and STATE_KEY in want:
        want[STATE_KEY] = {**legacy_state_feature(), "names": info["features"][STATE_KEY].get(
            "names")}
    problems = []
    if int(info["fps"]) != int(fps):
        problems.append(f"fps: dataset {info['fps']}, asked {fps}")
    if info.get("robot_type") != robot_type:
        problems.append(f"robot type: dataset {info.get('robot_type')!r}, asked "
                        f"{robot_type!r}")
    # the condition column is the writer's own, whichever way (datasets from before it
    # keep their conditions in the sidecar only)
    if diff := feature_mismatch(without(info["features"], CONDITION_KEY),
                                without(want, CONDITION_KEY)):
        problems.append("features: " + "; ".join(diff))
    return problems
