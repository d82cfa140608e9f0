import os
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests draw the same examples on every machine (CI's run is the run you can repeat);
# SHERLEARN_HYPOTHESIS=fuzz draws fresh ones, to search for new counterexamples
# (e.g. `SHERLEARN_HYPOTHESIS=fuzz .venv/bin/python -m pytest tests/test_safety_qp.py`).
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("fuzz", derandomize=False)
settings.load_profile(os.environ.get("SHERLEARN_HYPOTHESIS", "repeatable"))

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real SHER logs not found at {SHARED_DATA}")
    return SHARED_DATA
