"""Tidy per-run tables: one row per run with its sweep point, status, Newton count, final class and
features, from a run or sweep store or from the result of ``warp_filament.run``.

``per_run_columns(source)`` gives the columns as numpy arrays (no pandas needed);
``to_dataframe(source)`` the same as a ``pandas.DataFrame`` (pandas is imported only there), with
``class`` a categorical of the class names (categories in code order: flip, loop, knot,
unsettled; the 3D classes for a 3D store).
"""
from __future__ import annotations

import json

import numpy as np


def _from_store(path) -> tuple[dict, list]:
    """(columns, class names in category order) of a run or sweep store (or a sweep folder)."""
    import h5py

    from .classify import store_class_names
    from .summary import store_path

    path = store_path(path)
    with h5py.File(path, "r") as f:
        if "class" not in f:
            raise ValueError(f"{path}: holds no /class (not a store of run, sweep or rerun)")
        cols = {}
        shape = f["class"].shape                                # (runs,) or (P, R)
        if "points" in f:
            P, R = shape
            axes = json.loads(f["points"].attrs["axes"])
            pts = f["points"][()]
            cols["point"] = np.repeat(np.arange(P), R)
            for j, a in enumerate(axes):
                cols[a] = np.repeat(pts[:, j], R)
            cols["run"] = np.tile(np.arange(R), P)
        else:
            cols["run"] = np.arange(shape[0])
        cols["status"] = f["status"][()].ravel()
        cols["newton_max"] = f["newton_max"][()].ravel()
        cols["class"] = f["class"][()].ravel()
        for name, ds in (f["features"].items() if "features" in f else ()):
            cols[name] = ds[()].ravel()
        names = list(store_class_names(f))
    return cols, names


def _from_result(result) -> tuple[dict, list]:
    """(columns, class names) of a result of ``warp_filament.run`` (``results.with_classes``)."""
    from .classify import CLASS_NAMES, CLASS_NAMES_3D

    if not hasattr(result, "classes"):
        raise ValueError("this result holds no classes: use warp_filament.run(scene) (classify=True)")
    cols = {"run": np.arange(len(result.classes)), "status": np.asarray(result.status),
            "newton_max": np.asarray(result.newton_max), "class": np.asarray(result.classes)}
    cols.update({k: np.asarray(result.features[k]) for k in sorted(result.features)})   # as a store lists them
    return cols, list(CLASS_NAMES_3D if hasattr(result, "nodes") and not hasattr(result, "q") else CLASS_NAMES)


def per_run_columns(source) -> dict:
    """{column: (rows,) array}: point, the sweep axes and run (sweep stores), run, status,
    newton_max, class (int codes of ``classify.CLASS_CODES``) and every feature.  source: a store
    path (run or sweep, or a sweep folder) or a result of ``warp_filament.run``."""
    return (_from_result(source) if hasattr(source, "status") else _from_store(source))[0]


def to_dataframe(source):
    """``per_run_columns`` as a pandas DataFrame, with ``class`` a categorical of class names
    (needs pandas: ``pip install pandas``)."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("to_dataframe needs pandas (pip install pandas); "
                          "per_run_columns gives the same columns as numpy arrays") from None
    from .results import code_names

    cols, names = _from_result(source) if hasattr(source, "status") else _from_store(source)
    cols["class"] = pd.Categorical(code_names(cols["class"]), categories=names)
    return pd.DataFrame(cols)
