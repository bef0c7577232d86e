"""Test-suite setup: the Salt Cove data directory and a non-interactive matplotlib backend.

``REFSTATE_DFM_DATA`` defaults to ``<repo>/../shared/data`` (where CI keeps the files that we do
not redistribute); tests never use the network.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

os.environ.setdefault("REFSTATE_DFM_DATA", str(REPO.parent / "shared" / "data"))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

import matplotlib  # noqa: E402  (after MPLBACKEND is set)

matplotlib.use("Agg")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The directory with the Salt Cove CSV files (the test run needs it: a missing copy fails)."""
    path = Path(os.environ["REFSTATE_DFM_DATA"])
    if not (path / "salt_cove_fractures_vertical.csv").is_file():
        pytest.fail(f"Salt Cove data not found in REFSTATE_DFM_DATA={path}")
    return path
