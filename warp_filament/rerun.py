"""``warp-filament rerun STORE --out NEW``: run again the scene recorded in a run store, from its
stored initial states (/initial_q) on its grid (/grid), and compare every dataset of both stores.

The input is read once, at the start (``snapshot``): the comparison is with what was read then, so
a process that rewrites the input meanwhile cannot make a false verdict.  ``--out`` may not be the
input (the verdict would compare a file with itself).  The new store holds the initial states it
started from in its own /initial_q; its scene names no temporary file (the initial states are
passed to the engine directly, ``api.run(states=...)``).
"""
from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from .scene import SceneError

NEED = ("initial_q", "grid", "q", "scene")


def snapshot(path) -> dict:
    """Everything of the run store ``path`` in one read: {'datasets': {'/name': array}, 'scene':
    the /scene attributes, 'attrs': the root attributes}.  SceneError (naming the path) for a file
    that is not HDF5, a sweep store, or a store without /initial_q, /grid, /q, /scene."""
    import h5py

    from .validate import input_store

    p = input_store(path, "rerun: store")             # a regular HDF5 file (no data read yet)
    try:
        with h5py.File(p, "r") as f:
            if "points" in f and "initial_q" not in f:
                raise SceneError(f"rerun: store {path} is a sweep store; rerun takes a run store "
                                 "(run the sweep again into another folder to compare)")
            missing = [k for k in NEED if k not in f]
            if missing:
                raise SceneError(f"rerun: store {path} has no {', '.join('/' + k for k in missing)}")
            data = {}
            f.visititems(lambda name, o: data.__setitem__("/" + name, o[()]) if isinstance(o, h5py.Dataset) else None)
            scene = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["scene"].attrs.items()}
            attrs = dict(f.attrs)
    except OSError as e:
        raise SceneError(f"rerun: store {path} is not a readable HDF5 file: {str(e).splitlines()[0]}") from None
    return {"datasets": data, "scene": scene, "attrs": attrs}


def refuse_input_as_output(store_path, out) -> None:
    """SceneError when ``out`` is the input store itself (same file, or the same resolved path)."""
    same = Path(os.path.realpath(out)) == Path(os.path.realpath(store_path))
    if not same and os.path.exists(out):
        try:
            same = os.path.samefile(out, store_path)
        except OSError:
            pass
    if same:
        raise SceneError(f"rerun: --out {out} is the input store; write the rerun to another file "
                         "(comparing a store with itself says nothing)")


def rerun_device(requested, recorded) -> str | None:
    """The device to rerun on: the requested one, else the store's own when this machine has it."""
    device = requested or str(recorded or "") or None
    if device is not None and device.startswith("cuda") and requested is None:
        import warp as wp

        wp.init()
        if not wp.is_cuda_available():
            device = None                        # made on a GPU, rerun here on what there is
    return device


def rerun(store_path, out, *, device=None, overwrite: bool = False) -> tuple[Path, list[str]]:
    """Run the store's scene again from its /initial_q into ``out``; returns (path, the names of the
    datasets that differ from the input as read at the start)."""
    from . import store
    from .api import run
    from .validate import output_file, preflight_run

    refuse_input_as_output(store_path, out)
    snap = snapshot(store_path)
    output_file(out, overwrite=overwrite)
    scene = store.scene_from_attrs(snap["scene"])
    first = scene.first_step
    if first is None:                             # keep the original grid: its first step is in /grid
        first = float(snap["datasets"]["/grid"][1])
    again = replace(scene, first_step=first)
    q0 = np.asarray(snap["datasets"]["/initial_q"], dtype=np.float64)
    states = (np.cumsum(q0[:, 2:], axis=1), q0[:, :2].copy())
    dev = rerun_device(device, snap["attrs"].get("device"))
    preflight_run(again, out, overwrite=overwrite, device=dev, states=states)
    result = run(again, device=dev, states=states)
    path = store.write(out, again, result, q0, overwrite=overwrite)
    return path, store.compare_datasets(snap["datasets"], store.datasets(path), store_path, path)
