"""No noise on a machine without a GPU: importing wmimic prints nothing."""

from __future__ import annotations

import subprocess
import sys

import pytest

from wmimic._warp_init import _has_cuda_driver


@pytest.mark.skipif(_has_cuda_driver(), reason="this machine has a CUDA driver, so Warp has nothing to warn about")
def test_import_without_a_cuda_driver_is_quiet():
    out = subprocess.run([sys.executable, "-c", "import wmimic, warp; print(warp.get_device())"],
                         capture_output=True, text=True, check=True)
    assert out.stdout == "cpu\n"
    assert out.stderr == "", out.stderr
