"""Recording: sessions into LeRobot v3.0 datasets, with a full-rate MCAP log beside them.

- :mod:`sherlearn.record.dataset`: :class:`EpisodeWriter` (crash-safe, over lerobot's
  ``LeRobotDataset``), :func:`read_conditions`, :func:`load_dataset`, :func:`recover`.
- :mod:`sherlearn.record.mcap_log`: the full-rate MCAP session log and its reader.
- :mod:`sherlearn.record.operators`: operator name -> policy factory (``scripted`` built in).
- :mod:`sherlearn.record.session`: the record loop behind ``sherlearn record``.
- :mod:`sherlearn.record.convert`: MCAP log -> LeRobot dataset (``sherlearn convert``).

Importing this package imports none of lerobot, torch or mujoco.
"""

from sherlearn.record.dataset import (
    EpisodeWriter,
    check_dataset,
    dataset_features,
    load_dataset,
    read_conditions,
    recover,
)

__all__ = ["EpisodeWriter", "check_dataset", "dataset_features", "load_dataset",
           "read_conditions", "recover"]
