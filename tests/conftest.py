"""Test configuration: strict numerics (x64 everywhere, warnings as errors via pyproject),
and the location of the shared reference data, which tests skip without."""

from __future__ import annotations

import os
from pathlib import Path

import jax
import pytest

jax.config.update("jax_enable_x64", True)
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REFDATA = SHARED / "refdata"


@pytest.fixture(scope="session")
def refdata() -> Path:
    """``../shared/refdata`` beside the repository; tests that need it skip without it."""
    if not REFDATA.is_dir():
        pytest.skip(f"reference data not found at {REFDATA} (the shared/ folder beside the repo)")
    return REFDATA
