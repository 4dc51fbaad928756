"""Warp's initialization, quiet on a machine without a GPU."""

from __future__ import annotations

import ctypes
import os
import sys

import warp as wp

_DRIVERS = ("nvcuda.dll",) if sys.platform == "win32" else ("libcuda.so", "libcuda.so.1")


def _has_cuda_driver() -> bool:
    """Whether the NVIDIA CUDA driver library can be loaded, as Warp looks for it."""
    for name in _DRIVERS:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def init_warp():
    """Initializes Warp without its banner. Where no CUDA driver exists, Warp's native warning that it found none
    is not printed either: a CPU machine is a place wmimic runs on, and asking for a CUDA device there fails with
    Warp's own error."""
    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
    if wp.config.cuda_output is None:
        # cubins for the device's own architecture (Warp's choice depends on the driver version), so that a kernel
        # cache filled by `wmimic precompile` on another machine is the one a GPU machine loads from
        wp.config.cuda_output = "cubin"
    if _has_cuda_driver():
        wp.init()
        return
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
