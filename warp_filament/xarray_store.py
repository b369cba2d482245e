"""A run or sweep store as an ``xarray.Dataset`` (needs xarray), lazily when dask is installed.

The dimensions and coordinates are the store's HDF5 dimension scales (``store.describe``):
q (run, tau, component) or (point, run, tau, component), nodes (..., tau, node, node_component),
forces, status, class, features/* (variables named 'features/...'), the sweep axes as coordinates
of point, units in each variable's attributes.  Classes as named categories: ``class`` keeps the
int codes with the CF attributes ``flag_values`` / ``flag_meanings`` (the names in code order),
and ``class_name`` holds the name of every run's class.

Lazy (``lazy=True``, the default where dask is importable): every numeric dataset is a dask array
over the open HDF5 dataset, chunked as stored, so nothing is read until it is computed and a
store larger than memory can be opened; the file stays open until ``ds.close()`` (or use
``with open_xarray(path) as ds``).  ``lazy=False``: numpy arrays, read at once, file closed.
"""
from __future__ import annotations

import h5py
import numpy as np


def _dask_available() -> bool:
    try:
        import dask.array  # noqa: F401
    except ImportError:
        return False
    return True


def _text(v) -> np.ndarray:
    return np.array([x.decode() if isinstance(x, bytes) else x for x in np.asarray(v).ravel()]).reshape(np.shape(v))


def _data(obj, lazy: bool):
    """A dataset's values: a dask array over it (lazy, numeric, not scalar) or a numpy array."""
    if lazy and obj.ndim >= 1 and obj.dtype.kind in "biuf":
        import dask.array as da
        return da.from_array(obj, chunks=obj.chunks or "auto", lock=True)
    data = obj[()]
    return _text(data) if data.dtype.kind in "OS" else data


def _class_variables(f, labels) -> dict:
    """'class_name' (the class names of /class, same dims) and the attributes of /class."""
    from .classify import CLASS_CODES, store_class_names

    names = list(store_class_names(f))
    codes = [CLASS_CODES[n] for n in names]
    by_code = {v: k for k, v in CLASS_CODES.items()}
    cls = f["class"][()]
    named = np.vectorize(lambda c: by_code.get(int(c), ""), otypes=[object])(cls).astype(str)
    return {"class_name": (labels, named, {"categories": " ".join(names)}),
            "class_attrs": {"flag_values": np.array(codes, dtype=np.int64), "flag_meanings": " ".join(names)}}


def open_xarray(path, *, lazy: bool | None = None):
    """The store at ``path`` as an ``xarray.Dataset`` (module docstring).  lazy: dask arrays over the
    open file (default: when dask is importable); else numpy arrays read at once."""
    import xarray as xr

    lazy = _dask_available() if lazy is None else lazy
    f = h5py.File(path, "r")
    try:
        variables, coords = {}, {}

        def visit(name, obj):
            if not isinstance(obj, h5py.Dataset) or obj.ndim == 0:
                return
            labels = [d.label for d in obj.dims]
            if obj.is_scale:
                data = obj[()]
                coords[name.split("/")[-1]] = (labels[0] or name.split("/")[-1],
                                               _text(data) if data.dtype.kind in "OS" else data)
                return
            if not all(labels):
                return
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in obj.attrs.items()
                     if k in ("units", "codes")}
            variables[name] = (labels, _data(obj, lazy), attrs)
        f.visititems(visit)
        if "class" in variables:
            extra = _class_variables(f, variables["class"][0])
            variables["class"][2].update(extra["class_attrs"])
            variables["class_name"] = extra["class_name"]
        for c in (f["coords"].values() if "coords" in f else ()):
            coords[c.name.split("/")[-1]] = ("point", c[()])
        ds = xr.Dataset({k: (d, v, a) for k, (d, v, a) in variables.items()}, coords=coords)
        ds.attrs.update({k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()
                         if isinstance(v, (str, bytes, int, float, np.integer, np.floating))})
    except BaseException:
        f.close()
        raise
    if lazy:
        ds.set_close(f.close)
    else:
        f.close()
    return ds
