"""Warp's console output for the command line: quiet by default, everything with ``-v``.

Warp writes a banner at ``wp.init()`` and one "Module ... load" line per kernel module to stdout
(both at ``wp.LOG_INFO``, so ``wp.config.log_level = wp.LOG_WARNING`` silences them), and, on a
machine without a CUDA driver, a "Warp CUDA warning" line from its native library straight to
file descriptor 2 (no switch silences it): ``init`` captures that descriptor during ``wp.init()``
and writes back every other line.
"""
from __future__ import annotations

import os
import sys
import tempfile

NO_DRIVER = "Could not find or load the NVIDIA CUDA driver"


def init(verbose: bool = False) -> None:
    """Set Warp's log level (INFO when verbose, else WARNING) and initialise it; unless verbose, the
    native no-CUDA-driver warning is dropped from stderr (other lines are kept)."""
    import warp as wp

    wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING
    if verbose:
        wp.init()
        return
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            wp.init()
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            kept = [ln for ln in tmp.read().decode(errors="replace").splitlines(True) if NO_DRIVER not in ln]
    if kept:
        sys.stderr.write("".join(kept))
        sys.stderr.flush()
