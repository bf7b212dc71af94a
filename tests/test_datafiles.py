"""Every packaged benchmark data file is what its build script makes from ../shared/data."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import REPO


@pytest.mark.parametrize("benchmark", ["habitat", "alfred", "omnigibson", "minecraft"])
def test_packaged_data_is_reproducible_from_shared(shared_data, benchmark):
    script = REPO / "scripts" / f"build_{benchmark}_data.py"
    proc = subprocess.run(
        [sys.executable, str(script), "--shared", str(shared_data), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "up to date" in proc.stdout
