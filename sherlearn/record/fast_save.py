"""Faster saves of state-only episodes, with lerobot's own writer.

lerobot 0.6.1's ``save_episode`` spends most of its time in two per-row Python loops that a
dataset without images does not need: ``embed_images`` (a ``datasets.map`` that returns its
input unchanged when there is no image feature) and ``datasets.Dataset.from_dict`` encoding
each numpy row of each column (``Features.encode_column``). With ``fast_save=True`` (default)
and no image/video feature, for the duration of our ``save_episode`` the first is skipped and
the second gets its numeric columns as Arrow arrays, which ``datasets`` casts whole (see
:func:`fast_state_save`); everything else is lerobot's own writer.
``tests/test_record_dataset.py`` checks that the parquet files written either way are identical.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np


def _arrow_columns(mapping: Mapping[str, Any], features: Any) -> dict[str, Any]:
    """``mapping``'s numeric numpy columns as Arrow arrays of the ``features``' own types.

    ``datasets.Dataset.from_dict`` encodes a Python/numpy column row by row
    (``Features.encode_column``) but casts an Arrow array as a whole (``cast_array_to_feature``);
    for fixed-length float/int vectors both give the same table. Other columns pass unchanged.
    """
    import pyarrow as pa

    schema = features.arrow_schema
    out: dict[str, Any] = {}
    for name, data in mapping.items():
        typ = schema.field(name).type if name in schema.names else None
        col = data
        if isinstance(data, np.ndarray) and typ is not None:
            if (pa.types.is_fixed_size_list(typ) and data.ndim == 2
                    and data.shape[1] == typ.list_size and _numeric(typ.value_type)):
                flat = data.astype(typ.value_type.to_pandas_dtype()).reshape(-1)
                col = pa.FixedSizeListArray.from_arrays(pa.array(flat), type=typ)
            elif data.ndim == 1 and _numeric(typ):
                col = pa.array(data.astype(typ.to_pandas_dtype()))
        out[name] = col
    return out


def _numeric(typ: Any) -> bool:
    import pyarrow as pa

    return bool(pa.types.is_floating(typ) or pa.types.is_integer(typ))


class _DatasetsWithArrowColumns:
    """Stands for the ``datasets`` module inside lerobot's ``dataset_writer`` during one save:
    ``Dataset.from_dict`` gets its numeric columns as Arrow arrays; all else is ``datasets``."""

    def __init__(self, module: Any) -> None:
        self._module = module
        real = module.Dataset

        class Dataset(real):  # type: ignore[misc, valid-type]  # everything else: datasets'
            @staticmethod
            def from_dict(mapping: Mapping[str, Any], features: Any = None,
                          **kwargs: Any) -> Any:
                if features is not None:
                    mapping = _arrow_columns(mapping, features)
                return real.from_dict(mapping, features=features, **kwargs)

        self.Dataset = Dataset

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


@contextlib.contextmanager
def fast_state_save(enabled: bool) -> Iterator[None]:
    """During one save of a dataset without images: skip lerobot's ``embed_images`` (a no-op
    then, but a per-row ``datasets.map``), and hand ``Dataset.from_dict`` Arrow columns.

    Guarded: only where ``lerobot.datasets.dataset_writer`` still calls a module-level
    ``embed_images`` and ``datasets.Dataset.from_dict``; otherwise lerobot's own path runs
    unchanged. ``tests/test_record_dataset.py`` checks that the files are the same either way.
    """
    if not enabled:
        yield
        return
    import datasets
    from lerobot.datasets import dataset_writer

    original = getattr(dataset_writer, "embed_images", None)
    if (original is None or getattr(original, "__name__", "") != "embed_images"
            or getattr(dataset_writer, "datasets", None) is not datasets):
        yield
        return
    dataset_writer.embed_images = lambda ds: ds
    dataset_writer.datasets = _DatasetsWithArrowColumns(datasets)
    try:
        yield
    finally:
        dataset_writer.embed_images = original
        dataset_writer.datasets = datasets
