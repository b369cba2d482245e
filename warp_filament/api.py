"""Python entry points: run a scene and get its records, or write them to a store."""
from __future__ import annotations

import sys
import time

import numpy as np

from .engine import BatchResult, simulate
from .scene import Scene, initial_states


def _progress_printer(stream=sys.stderr):
    t0 = time.perf_counter()

    def show(done, total):
        el = time.perf_counter() - t0
        left = el / done * (total - done) if done else float("nan")
        stream.write(f"\r  {done}/{total} records  {el:6.1f} s elapsed  ~{left:6.1f} s left")
        if done == total:
            stream.write("\n")
        stream.flush()
    return show


def run(scene: Scene, *, device: str | None = None, progress: bool = False) -> BatchResult:
    """Integrate every run of ``scene`` in one batch on ``device`` (default: CUDA if present, else CPU)."""
    theta0, x1 = initial_states(scene)
    return simulate(theta0, x1, scene.bu, scene.a, scene.clamp or 0.0, scene.gamma, scene.t_end,
                    scheme=scene.scheme, steps=scene.steps, first_step=scene.first_step,
                    growth_m=scene.growth_m, n_times=scene.output_times, precision=scene.precision,
                    device=device, max_newton=scene.max_newton, clamp_on=scene.clamp is not None,
                    progress=_progress_printer() if progress else None)


def run_to_store(scene: Scene, out, *, device: str | None = None, overwrite: bool = False,
                 progress: bool = False):
    """run() and write the HDF5 store ``out``; returns (result, path)."""
    from pathlib import Path

    from . import store

    if Path(out).exists() and not overwrite:
        raise FileExistsError(f"{out} exists; pass --overwrite to replace it")
    theta0, x1 = initial_states(scene)
    q0 = np.concatenate([x1, theta0[:, :1], np.diff(theta0, axis=1)], axis=1)
    result = run(scene, device=device, progress=progress)
    return result, store.write(out, scene, result, q0, overwrite=overwrite)
