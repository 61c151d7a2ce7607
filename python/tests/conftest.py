import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def racer_bin():
    """The `racer` program built by cargo (scripts/test.sh builds it before pytest runs)."""
    exe = os.environ.get("RACER_BIN") or str(ROOT / "target" / "release" / "racer")
    if not os.path.exists(exe):
        exe = shutil.which("racer")
    assert exe, "build the racer program first: cargo build --release"
    return exe


@pytest.fixture(scope="session")
def examples():
    return ROOT / "examples"
