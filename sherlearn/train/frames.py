"""A dataset's camera frames in memory for training: each video feature decoded once, with
lerobot's own decoder, into a uint8 array whose row k is row k of the
:class:`~sherlearn.train.data.Columns` they are trained with.

    Columns (rows, episode bounds, fps after --fps) -> (episode, frame_index, timestamp) per row
    --lerobot.datasets.video_utils.decode_video_frames (pyav, the dataset's tolerance, one
    episode at a time, in blocks of 512, torch on one thread)--> uint8 (N, 3, H, W)

Only the rows that are trained on are decoded (after ``--fps``), so memory is
``N x 3 x H x W`` bytes per camera: 27.6 kB a frame at 96x96, i.e. 50 episodes of 80 s at
25 fps (100,000 frames) hold 2.8 GB, and at the 100 Hz control rate four times that; train an
image policy at the camera's rate (``--fps 25``). The statistics are lerobot's (``meta.stats``:
per channel, of frames scaled to [0, 1]), never recomputed.

Speed (128x128 AV1, 512 frames of one episode, 2 shared CPUs at load ~11): lerobot's pyav path
0.23 s and its torchcodec path 0.89 s with torch on one thread, but 24 s and 5.9 s with torch's
two threads (its per-frame ``permute().contiguous()`` copy stalls on a busy machine); so the
decoding runs on one torch thread and through pyav (the same pixels as the dataset's own
torchcodec reads: tests/test_image_policy.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import DatasetError
from sherlearn.train.data import Columns, open_dataset

BLOCK = 512  # timestamps per decode call: bounds the decoder's temporary tensors
BACKEND = "pyav"  # lerobot's sequential decoder: the fastest here (see above)


@dataclass
class Frames:
    """Decoded camera frames, one row per Columns row, and lerobot's statistics of them."""

    arrays: dict[str, NDArray[np.uint8]]  # key -> (N, 3, H, W), uint8
    stats: dict[str, dict[str, NDArray[np.float32]]]  # key -> mean/std/min/max, (3,), in [0, 1]

    @property
    def nbytes(self) -> int:
        return int(sum(a.nbytes for a in self.arrays.values()))

    def shape(self, key: str) -> tuple[int, int, int]:
        """(channels, height, width) of ``key``'s frames (lerobot's VISUAL layout)."""
        c, h, w = self.arrays[key].shape[1:]
        return int(c), int(h), int(w)


def row_timestamps(ds: Any, cols: Columns) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Each row's episode and timestamp [s] in the dataset (rows of a ``--fps`` subsample
    are every ``stride``-th frame of their episode)."""
    rec_fps = int(ds.fps)
    if cols.fps <= 0 or rec_fps % cols.fps:
        raise DatasetError(f"columns at {cols.fps} fps do not subsample the dataset's {rec_fps}")
    stride = rec_fps // cols.fps
    frame = (np.arange(cols.num_frames) - cols.ep_start) * stride
    table = ds.hf_dataset.with_format(None).data
    ep = np.asarray(table.column("episode_index").to_numpy(), dtype=np.int64)
    fi = np.asarray(table.column("frame_index").to_numpy(), dtype=np.int64)
    ts = np.asarray(table.column("timestamp").to_numpy(), dtype=np.float64)
    lookup = {(int(e), int(f)): t for e, f, t in zip(ep, fi, ts, strict=True)}
    try:
        stamps = np.array([lookup[(int(e), int(f))]
                           for e, f in zip(cols.episode_index, frame, strict=True)])
    except KeyError as err:
        raise DatasetError(f"dataset {cols.root}: no frame {err} (episode, frame_index) for "
                           "a training row; the columns do not come from this dataset") from None
    return cols.episode_index, stamps


def _decode_episode(ds: Any, key: str, episode: int, stamps: NDArray[np.float64]
                    ) -> NDArray[np.uint8]:
    """``stamps`` [s, from the episode's start] of ``episode``'s video, uint8 (n, 3, H, W)."""
    from lerobot.datasets.video_utils import decode_video_frames

    ep = ds.meta.episodes[int(episode)]
    start = float(ep[f"videos/{key}/from_timestamp"])
    path = ds.root / ds.meta.get_video_file_path(int(episode), key)
    parts = []
    for lo in range(0, stamps.size, BLOCK):
        query = [start + float(t) for t in stamps[lo:lo + BLOCK]]
        out = decode_video_frames(path, query, ds.tolerance_s, BACKEND, return_uint8=True)
        parts.append(np.asarray(out.numpy(), dtype=np.uint8))
    return np.concatenate(parts) if parts else np.zeros((0, 3, 1, 1), np.uint8)


def _camera_stats(ds: Any, key: str) -> dict[str, NDArray[np.float32]]:
    st = ds.meta.stats.get(key) if ds.meta.stats else None
    if st is None:
        raise DatasetError(f"dataset {ds.root} has no statistics for {key} (meta/stats.json)")
    return {s: np.asarray(st[s], dtype=np.float32).reshape(-1)
            for s in ("mean", "std", "min", "max")}


def load_frames(cols: Columns, keys: tuple[str, ...] | None = None) -> Frames:
    """Decode the camera features ``keys`` (default: every one of the dataset's) for the rows
    of ``cols``.

    Raises:
        DatasetError: a key that is not a video feature of the dataset, or frames lerobot's
            decoder cannot find at the rows' timestamps (the message says which).
    """
    ds = open_dataset(cols.root)
    feats = ds.meta.features
    keys = cols.image_keys if keys is None else keys
    for k in keys:
        if feats.get(k, {}).get("dtype") != "video":
            raise DatasetError(f"dataset {cols.root}: {k} is not a video feature (have "
                               f"{list(cols.image_keys)}); record with `sherlearn record --video`")
    episodes, stamps = row_timestamps(ds, cols)
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        arrays = {k: _decode_key(ds, cols, k, episodes, stamps) for k in keys}
    finally:
        torch.set_num_threads(threads)
    return Frames(arrays, {k: _camera_stats(ds, k) for k in keys})


def _decode_key(ds: Any, cols: Columns, k: str, episodes: NDArray[np.int64],
                stamps: NDArray[np.float64]) -> NDArray[np.uint8]:
    """Camera ``k`` at every row of ``cols``, episode by episode."""
    h, w, c = (int(s) for s in ds.meta.features[k]["shape"])
    out = np.empty((cols.num_frames, c, h, w), dtype=np.uint8)
    for e in np.unique(episodes):
        rows = np.flatnonzero(episodes == e)
        try:
            out[rows] = _decode_episode(ds, k, int(e), stamps[rows])
        except Exception as err:  # noqa: BLE001 - lerobot's decoders raise many kinds
            first = (str(err).splitlines() or [""])[0][:160]
            raise DatasetError(f"dataset {cols.root}: cannot decode {k} of episode {e} "
                               f"({type(err).__name__}: {first})") from None
    return out
