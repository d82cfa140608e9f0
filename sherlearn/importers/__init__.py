"""Import recorded sessions into sherlearn datasets: ``sherlearn import PATH... --root DIR``.

    PATH (file or folder) -> sources: SHER robot-log CSV | other CSV + column map
                                      | ROS 1 bag | ROS 2 bag | MCAP (rosbags, topic map)
      -> Episode (every dataset feature, NaN where the source has nothing) per file
      -> EpisodeWriter (sherlearn.record.writer): a LeRobot v3.0 dataset, one episode per source

Everything is parsed before anything is written, so a malformed file leaves no half dataset.
CSV rows are taken one per frame (no resampling: force metrics stay those of the file), so the
dataset's fps is the CSV's measured rate rounded to an integer unless ``fps`` is given; bags are
sampled onto the fps grid. See :mod:`sherlearn.importers.csv_log` for the SHER log's columns and
units and the column-map format, :mod:`sherlearn.importers.bag` for the topic map.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sherlearn.errors import ConfigError, DatasetError
from sherlearn.importers.bag import TopicMap, is_bag, load_topic_map, read_bag
from sherlearn.importers.csv_log import (
    ColumnMap,
    is_sher_robot_log,
    load_column_map,
    read_csv,
    sher_robot_log_map,
)
from sherlearn.importers.frames import Episode
from sherlearn.params import CONTROL_RATE_HZ

__all__ = [
    "ColumnMap", "Episode", "ImportResult", "TopicMap", "import_paths", "load_column_map",
    "load_topic_map", "read_bag", "read_csv", "read_sources", "sher_robot_log_map",
]

DEFAULT_REPO_ID = "sherlearn/imported"
RATE_TOLERANCE = 0.05
"""A CSV whose measured rate is further than this from the dataset's fps is refused."""


@dataclass(frozen=True)
class ImportResult:
    root: Path
    fps: int
    episodes: list[tuple[int, str, int]]  # (episode index, source file, frames)


def expand(paths: list[str | Path]) -> list[Path]:
    """Files and folders -> the source files (folders: CSVs, bags, MCAPs inside, sorted)."""
    out: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise DatasetError(f"{p}: no such file or folder")
        if is_bag(p) or p.is_file():
            out.append(p)
            continue
        found = sorted(q for q in p.rglob("*") if q.suffix.lower() in (".csv", ".bag", ".mcap")
                       and q.is_file() and not (q.parent / "metadata.yaml").exists())
        found += sorted(q for q in p.rglob("metadata.yaml"))
        found = [q.parent if q.name == "metadata.yaml" else q for q in found]
        if not found:
            raise DatasetError(f"{p}: no CSV, bag or MCAP files in this folder")
        out += found
    return out


def read_sources(paths: list[str | Path], column_map: ColumnMap | None = None,
                 topic_map: TopicMap | None = None, fps: int | None = None) -> list[Episode]:
    """Parse every source into an Episode (bags on the ``fps`` grid)."""
    episodes = []
    for p in expand(paths):
        if is_bag(p):
            episodes.append(read_bag(p, topic_map, fps))
        elif p.suffix.lower() in (".csv", ".txt", ".log") or column_map is not None:
            if column_map is not None:
                cmap = column_map
            elif is_sher_robot_log(p):
                cmap = sher_robot_log_map()
            else:
                raise DatasetError(
                    f"{p}: not a SHER robot log (its first line should start with '# ' and name "
                    "ScleraForceNorm_mN, RobotPosition0, ...); for another CSV layout pass "
                    "--column-map MAP.yaml (template: sherlearn import --print-column-map)")
            episodes.append(read_csv(p, cmap))
        else:
            raise DatasetError(f"{p}: unknown kind of file; give .csv files (SHER robot logs, or "
                               "with --column-map), ROS 1 .bag, ROS 2 bag folders or .mcap")
    return episodes


def choose_fps(episodes: list[Episode], fps: int | None) -> int:
    """The dataset's fps: given, else the CSVs' common measured rate, else the control rate."""
    rates = [(e.condition.get("file", "?"), e.rate_hz) for e in episodes if e.rate_hz]
    if fps is None:
        fps = int(round(rates[0][1])) if rates else CONTROL_RATE_HZ
        if fps < 1:
            raise DatasetError(f"{rates[0][0]}: rows come at {rates[0][1]:.2g} Hz, below 1 fps; "
                               "pass --fps")
    elif fps < 1:
        raise ConfigError(f"--fps must be a positive integer, got {fps}")
    for name, rate in rates:
        assert rate is not None
        if abs(rate - fps) / fps > RATE_TOLERANCE:
            raise DatasetError(f"{name}: rows come at {rate:.1f} Hz but the dataset is at {fps} "
                               "fps (CSV rows are taken one per frame); import it separately "
                               "or pass a matching --fps")
    return fps


def import_paths(paths: list[str | Path], root: str | Path, *, fps: int | None = None,
                 column_map: ColumnMap | None = None, topic_map: TopicMap | None = None,
                 repo_id: str = DEFAULT_REPO_ID, resume: bool = False) -> ImportResult:
    """Import sources into the dataset at ``root`` (new, or appended to with ``resume``)."""
    from sherlearn.record.writer import EpisodeWriter

    if fps is not None and fps < 1:
        raise ConfigError(f"--fps must be a positive integer, got {fps}")
    if fps is None and topic_map is not None and topic_map.fps:
        fps = topic_map.fps
    csv_first = read_sources([p for p in expand(paths) if not is_bag(p)], column_map)
    fps = choose_fps(csv_first, fps)
    bags = read_sources([p for p in expand(paths) if is_bag(p)], None, topic_map, fps)
    episodes = csv_first + bags
    # One commit at the end: an import is redone whole if it is interrupted.
    every = max(1, len(episodes))
    writer = (EpisodeWriter.resume(root, repo_id=repo_id, fps=fps, checkpoint_every=every)
              if resume else EpisodeWriter.create(root, repo_id=repo_id, fps=fps,
                                                  checkpoint_every=every))
    done = []
    try:
        for ep in episodes:
            for i in range(ep.length):
                writer.add_frame(ep.frame(i), ep.task)
            index = writer.save_episode(ep.condition)
            done.append((index, str(ep.condition.get("file", "?")), ep.length))
    finally:
        writer.finalize()
    return ImportResult(Path(root), fps, done)
