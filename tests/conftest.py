"""Shared test set-up: offscreen Qt, a private per-user data folder, paths to the shared real
data and pydicom's test files."""

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("MPLBACKEND", "Agg")
# the per-user data folder (the labeller's recovery files, utmr.labeler.recovery) is never the
# user's own: a temporary one for the run, and each test's own (private_data_folder)
os.environ["UTMR_DATA_DIR"] = tempfile.mkdtemp(prefix="utmr-test-data-")
atexit.register(shutil.rmtree, os.environ["UTMR_DATA_DIR"], True)

PROJECT_ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"
KCL_SERIES = SHARED_DATA / "kcl_tse_wire"
SCREENSHOTS = PROJECT_ROOT / "test-output" / "screenshots"


@pytest.fixture(autouse=True)
def private_data_folder(tmp_path_factory, monkeypatch):
    """Each test's own per-user data folder: one test's recovery files cannot reach another."""
    monkeypatch.setenv("UTMR_DATA_DIR", str(tmp_path_factory.mktemp("utmr-data")))


@pytest.fixture(scope="session")
def kcl_series() -> Path:
    """The real Philips TSE series (100 frames, 320 x 320), read in place from ../shared/data."""
    if not KCL_SERIES.is_dir():
        pytest.skip(f"shared real data not found at {KCL_SERIES}")
    return KCL_SERIES


@pytest.fixture(scope="session")
def screenshot_dir() -> Path:
    """Folder where GUI tests save screenshots for people to look at (test-output/screenshots)."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS
