"""Recording: sessions into LeRobot v3.0 datasets, with a full-rate MCAP log beside them.

Datasets (one purpose a module):

- :mod:`sherlearn.record.dataset`: read a dataset: :func:`load_dataset`, :func:`check_dataset`,
  :func:`read_conditions`, :func:`recover` (and the writer's names, re-exported).
- :mod:`sherlearn.record.writer`: :class:`EpisodeWriter` (crash-safe, over lerobot's
  ``LeRobotDataset``); :mod:`sherlearn.record.lerobot_io` and :mod:`sherlearn.record.fast_save`:
  how it drives lerobot's writer.
- :mod:`sherlearn.record.spec`: a dataset's features and names; :mod:`sherlearn.record.sidecar`:
  ``meta/sherlearn.json`` (conditions, commits).
- :mod:`sherlearn.record.staging`: atomic saves; :mod:`sherlearn.record.integrity`: intact,
  interrupted or damaged; :mod:`sherlearn.record.files`: file names, rename order, durable writes;
  :mod:`sherlearn.record.repair`: ``sherlearn repair``.

Session logs and the rest:

- :mod:`sherlearn.record.mcap_log`: the full-rate MCAP session log (writer);
  :mod:`sherlearn.record.mcap_read`: its reader; :mod:`sherlearn.record.mcap_schemas`: its
  schemas; :mod:`sherlearn.record.foxglove_msgs`: Foxglove's message schemas.
- :mod:`sherlearn.record.session`: the record loop behind ``sherlearn record`` (its agent comes
  from the caller: ``sherlearn.agents``); :mod:`sherlearn.record.config`: what it records;
  :mod:`sherlearn.record.microscope`: the ``--video`` images (the vision step's frames).
- :mod:`sherlearn.record.convert`: MCAP log -> LeRobot dataset (``sherlearn convert``).
- :mod:`sherlearn.record.view`: ``sherlearn view``.

Importing this package imports none of lerobot, torch or mujoco.
"""

from sherlearn.record.dataset import (
    check_dataset,
    load_dataset,
    read_conditions,
    recover,
)
from sherlearn.record.spec import dataset_features
from sherlearn.record.writer import EpisodeWriter

__all__ = ["EpisodeWriter", "check_dataset", "dataset_features", "load_dataset",
           "read_conditions", "recover"]
