"""HDF5 store of one run of a scene: written to a temporary file and renamed, never half-written.

Layout: /t (n_times) physical times, /tau (n_times) = t / t_final, /q (runs, n_times, N+2) in the
order (x_1, y_1, theta_1, alpha_2..alpha_N), /forces (runs, n_times, 4) = (f_0x, f_0y, f_Nx, f_Ny),
/status (runs,) int codes (attribute 'codes' maps them), /status_message (runs,) strings,
/newton_max (runs,), /initial_q (runs, N+2), /class (runs,) final-shape codes and /features/*
(runs,) as in sweep stores (``write_classes``), /scene attributes (every Scene field, None as "")
and root attributes with the provenance (code and Warp versions, device, scheme, wall time).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from . import __version__


def write(path, scene, result, initial_q, *, overwrite: bool = False) -> Path:
    """Write the store atomically; refuses an existing path unless overwrite."""
    import warp as wp

    from .engine import STATUS_MESSAGES

    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass --overwrite (overwrite=True) to replace it")
    tmp = path.with_name(path.name + ".partial")
    with h5py.File(tmp, "w") as f:
        f["t"] = result.t[0]
        f["tau"] = result.tau
        f["q"] = result.q
        if scene.output_forces:
            f["forces"] = result.forces
        st = f.create_dataset("status", data=result.status.astype(np.int32))
        st.attrs["codes"] = json.dumps(STATUS_MESSAGES)
        f["status_message"] = np.array([STATUS_MESSAGES.get(int(c), "unknown") for c in result.status],
                                       dtype=h5py.string_dtype())
        f["newton_max"] = result.newton_max
        f["initial_q"] = initial_q
        g = f.create_group("scene")
        for k, v in scene.to_dict().items():
            g.attrs[k] = "" if v is None else v
        f.attrs.update({
            "warp_filament_version": __version__, "warp_version": wp.config.version,
            "device": result.device, "scheme": scene.scheme, "precision": scene.precision,
            "steps_total": result.info["steps_total"], "wall_s": result.wall_s,
        })
        f["grid"] = result.grid
        write_classes(f, result.tau, result.q, result.status)
    os.replace(tmp, path)
    return path


def write_classes(h, tau, q, status) -> None:
    """/class (...) final-shape codes (attribute 'codes': flip 0, loop 1, knot 2, unsettled 3) and
    /features/* (``classify.classify``) into the open HDF5 file or group ``h``, for the records
    q (..., n_times, N+2) with status (...) of a run store (runs,) or a sweep store (points, runs)."""
    from .classify import CLASS_CODES, classify

    q = np.asarray(q)
    lead = q.shape[:-2]
    cls, feats = classify(tau, q.reshape(-1, *q.shape[-2:]), np.asarray(status).reshape(-1))
    h["class"] = np.asarray(cls).reshape(lead)
    h["class"].attrs["codes"] = json.dumps(CLASS_CODES)
    for k, v in feats.items():
        h[f"features/{k}"] = np.asarray(v).reshape(lead)


def read(path) -> dict:
    """The store as a dict of numpy arrays (+ 'scene' and 'attrs' dicts)."""
    with h5py.File(path, "r") as f:
        out = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
        out["scene"] = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["scene"].attrs.items()}
        out["attrs"] = dict(f.attrs)
    return out


def scene_of(path):
    """The Scene a run store was made from (its /scene attributes; "" stands for None)."""
    from .scene import Scene, scene_fields

    attrs = read(path)["scene"]
    kw = {}
    for k in scene_fields():
        v = attrs.get(k, None)
        if isinstance(v, bytes):
            v = v.decode()
        if isinstance(v, str) and v == "":
            v = None
        if hasattr(v, "item"):
            v = v.item()
        kw[k] = v
    return Scene(**kw)
