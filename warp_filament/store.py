"""HDF5 store of one run of a scene: written to a temporary file and renamed, never half-written.

Layout: /t (n_times) physical times, /tau (n_times) = t / t_final, /q (runs, n_times, N+2) in the
order (x_1, y_1, theta_1, alpha_2..alpha_N), /nodes (runs, n_times, N+1, dim) the node positions
x_1..x_{N+1} (float64, ``record_nodes``; dim 2 here, 3 for 3D records), /forces (runs, n_times, 4) = (f_0x, f_0y, f_Nx, f_Ny),
/status (runs,) int codes (attribute 'codes' maps them), /status_message (runs,) strings,
/newton_max (runs,), /initial_q (runs, N+2), /settle_q (runs, N+2) the state at the settle time
(attribute 'tau': ``classify.SETTLE_TAU``, recorded whatever ``output.times`` is), /class (runs,)
final-shape codes and /features/* (runs,) as in sweep stores (``class_datasets``: from the settle
state and the final state), /scene attributes (every Scene field, None as "")
and root attributes: device, scheme, wall time and the provenance of ``provenance.write`` (package
version, git commit, UTC time, command line, host, device model, Warp and CUDA versions).

Durability (shared with the sweep's batch files and merged store): ``durable_replace`` fsyncs the
temporary file, renames it and fsyncs the folder, so a store that has its final name is complete on
disk; every dataset carries a ``sha256`` attribute (``add_checksums``) of its content, which
``verify`` recomputes to tell a damaged or truncated file from a good one.  ``fault_point`` lets the
fault-injection tests kill the process (SIGKILL) at a named point of a write (environment variable
WARP_FILAMENT_FAULT = "name" or "name@k": the k-th time that point is reached).
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
from pathlib import Path

import h5py
import numpy as np

from . import __version__, provenance


FAULT_ENV = "WARP_FILAMENT_FAULT"
_fault_counts: dict = {}


def fault_point(name: str) -> None:
    """Kill this process with SIGKILL when WARP_FILAMENT_FAULT names this point (fault-injection tests;
    "name@k": on its k-th passage; "name@k=TERM": send SIGTERM (or =HUP, =INT) once instead).  Does
    nothing otherwise."""
    want = os.environ.get(FAULT_ENV)
    if not want:
        return
    want, _, sig = want.partition("=")              # "name@k=TERM": send SIGTERM instead
    point, _, k = want.partition("@")
    if point != name:
        return
    _fault_counts[name] = _fault_counts.get(name, 0) + 1
    if _fault_counts[name] == (int(k) if k else 1) or (not sig and _fault_counts[name] > (int(k) if k else 1)):
        os.kill(os.getpid(), getattr(signal, f"SIG{sig}") if sig else signal.SIGKILL)


def fsync_dir(folder) -> None:
    """fsync a folder, so that a rename in it is on disk (``atomic.fsync_dir``)."""
    from .atomic import fsync_dir as _fsync_dir

    _fsync_dir(folder)


def durable_replace(tmp, final, fault: str = "store", *, no_clobber: bool = False) -> Path:
    """fsync ``tmp``, rename it to ``final``, fsync the folder (``atomic.replace``)."""
    from .atomic import replace

    return replace(tmp, final, no_clobber=no_clobber, fault=fault)


CHECKSUM_BLOCK = 32 << 20      # bytes of a dataset read at a time to checksum it


def checksum(data) -> str:
    """sha256 of a dataset's content: dtype, shape and bytes (strings: their UTF-8 bytes).  data: an
    array, or an h5py dataset, read in C order by blocks of at most CHECKSUM_BLOCK bytes (or one
    innermost row): slices along the outermost axis whose sub-arrays fit, one index at a time
    along the axes before it (bounded memory whatever the leading sizes, e.g. runs per point; the
    same digest as the whole array's)."""
    if isinstance(data, h5py.Dataset):
        if data.ndim >= 1 and data.size and data.dtype.kind in "biuf":
            h = hashlib.sha256(f"{data.dtype.str}{data.shape}".encode())
            shape = data.shape
            sub = [data.dtype.itemsize * int(np.prod(shape[a + 1:])) for a in range(len(shape))]
            axis = next(a for a in range(len(shape)) if sub[a] <= CHECKSUM_BLOCK or a == len(shape) - 1)
            step = max(1, CHECKSUM_BLOCK // max(1, sub[axis]))
            for lead in np.ndindex(*shape[:axis]):
                for i in range(0, shape[axis], step):
                    h.update(np.ascontiguousarray(data[lead + (slice(i, i + step),)]).tobytes())
            return h.hexdigest()
        data = data[()]
    arr = np.asarray(data)
    h = hashlib.sha256(f"{arr.dtype.str if arr.dtype != object else 'str'}{arr.shape}".encode())
    if arr.dtype == object or arr.dtype.kind in "SU":
        for x in arr.reshape(-1):
            h.update((x if isinstance(x, bytes) else str(x).encode()) + b"\0")
    else:
        h.update(_raw(arr))
    return h.hexdigest()


def _raw(arr: np.ndarray) -> np.ndarray:
    """The bytes of ``arr`` in C order as a flat uint8 array (a view, no copy, of a contiguous one)."""
    return np.ascontiguousarray(arr).reshape(-1).view(np.uint8)


class StreamedChecksum:
    """``checksum`` of an h5py dataset computed while it is written, for writes that cover it in C
    order (consecutive ranges of the flattened leading axes, each exactly once): ``add(start, values)``
    with ``start`` the flat index (over the leading axes of ``values``' first dimension) where they go.
    ``digest()``: the checksum, or None when a write broke the order (then ``add_checksums`` reads it)."""

    def __init__(self, dataset):
        self.dtype, self.next, self.ok = dataset.dtype, 0, True
        self.rows = int(np.prod(dataset.shape[:2])) if dataset.ndim >= 2 else int(dataset.shape[0])
        self.h = hashlib.sha256(f"{dataset.dtype.str}{dataset.shape}".encode())

    def add(self, start: int, values) -> None:
        arr = np.ascontiguousarray(values, dtype=self.dtype)
        if not self.ok or start != self.next:
            self.ok = False
            return
        self.h.update(_raw(arr))
        self.next = start + arr.shape[0]

    def digest(self) -> str | None:
        return self.h.hexdigest() if self.ok and self.next == self.rows else None


def add_checksums(f, known: dict | None = None) -> None:
    """Attach a ``sha256`` attribute to every dataset of the open h5py file ``f``; known: {dataset
    name: digest} already computed (``StreamedChecksum``), the others are read back and hashed."""
    known = {k.lstrip("/"): v for k, v in (known or {}).items() if v is not None}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            obj.attrs["sha256"] = known[name] if name in known else checksum(obj)
    f.visititems(visit)
    f.attrs["checksums"] = "sha256 of each dataset's content in its 'sha256' attribute"


def verify(path, require=True) -> str | None:
    """None when ``path`` opens as HDF5 and every dataset matches its ``sha256`` attribute, else a
    one-line description of the damage.  require: a dataset without a checksum is damage too."""
    try:
        with h5py.File(path, "r") as f:
            bad = []

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    want = obj.attrs.get("sha256")
                    if want is None:
                        if require:
                            bad.append(f"/{name} has no checksum")
                    elif checksum(obj) != (want.decode() if isinstance(want, bytes) else want):
                        bad.append(f"/{name} fails its checksum")
            f.visititems(visit)
    except Exception as e:       # truncated, not HDF5, unreadable chunk: damaged either way
        return f"cannot be read ({str(e).splitlines()[0] if str(e) else type(e).__name__})"
    return "; ".join(bad) if bad else None


def write(path, scene, result, initial_q, *, overwrite: bool = False) -> Path:
    """Write the store atomically and durably (``atomic.writing``: a temporary name unique to this
    process, fsynced and renamed; a ``sha256`` per dataset); refuses an existing path unless overwrite,
    a folder, or a missing parent folder (``validate.output_file``); without overwrite a store that
    another process put under ``path`` meanwhile is kept (FileExistsError).  A failed write leaves no
    temporary file of this process; stale ones of dead processes are removed."""
    from .atomic import writing
    from .validate import output_file

    path = output_file(path, overwrite=overwrite)
    with writing(path, no_clobber=not overwrite, fault="store") as tmp:    # unique to this process
        if getattr(scene, "dimension", 2) == 3:
            _write3d(tmp, scene, result, initial_q)
        else:
            _write(tmp, scene, result, initial_q)
    return path


def write_run_info(f, scene, result, status_messages: dict) -> None:
    """What every run store (2D and 3D) holds besides its records: /status (runs,) with its codes,
    /status_message, /newton_max, /grid, the /scene attributes, the scene as JSON and the root
    attributes (versions, device, scheme, precision, steps, wall time)."""
    import warp as wp

    st = f.create_dataset("status", data=result.status.astype(np.int32))
    st.attrs["codes"] = json.dumps(status_messages)
    f["status_message"] = np.array([status_messages.get(int(c), "unknown") for c in result.status],
                                   dtype=h5py.string_dtype())
    f["newton_max"] = result.newton_max
    g = f.create_group("scene")
    for k, v in scene.to_dict().items():
        g.attrs[k] = "" if v is None else v
    f.attrs.update({"warp_filament_version": __version__, "warp_version": wp.config.version,
                    "device": result.device, "scheme": scene.scheme, "precision": scene.precision,
                    "steps_total": result.info["steps_total"], "wall_s": result.wall_s})
    provenance.write(f, result.device)
    f["grid"] = result.grid
    f.attrs["scene_json"] = json.dumps(scene.to_dict())


def _write(tmp, scene, result, initial_q):
    """The 2D run store (the layout of docs/outputs.md) into the file ``tmp``; initial_q (runs, N+2)."""
    from .engine import STATUS_MESSAGES

    keep = slice(None) if scene.output_keep == "all" else slice(-1, None)     # output.keep = "final"
    with h5py.File(tmp, "w") as f:
        f["t"] = result.t[0][keep]
        f["tau"] = result.tau[keep]
        f["q"] = result.q[:, keep]
        x = record_nodes(result.q)
        f["nodes"] = x[:, keep]
        if scene.output_forces:
            f["forces"] = result.forces[:, keep]
        f["initial_q"] = initial_q
        write_settle(f, result)
        write_run_info(f, scene, result, STATUS_MESSAGES)
        write_classes(f, result.tau, result.q, result.status, scene.contact, x, settle_q=result.settle_q,
                      settle_tau=result.settle_tau)
        describe(f, ("run",), scene.n_segments)
        add_checksums(f)


def _write3d(tmp, scene, result, initial_p):
    """The 3D run store into the file ``tmp``: /nodes (runs, n_times, N+1, 3), /frames_d1 (runs,
    n_times, N, 3) the material frame vector d1 of each link, /quaternions (runs, n_times, N, 4)
    (w, x, y, z) of P_i = R_i R_0^T, /forces (runs, n_times, 6) = (f_0, f_N), /initial_quaternions
    (runs, N, 4), /settle_nodes, the 3D classes and features (``topology.classify``) plus
    /features/twist (turns); the rest as the 2D store (docs/outputs.md)."""
    from .engine3d import STATUS_MESSAGES3D

    keep = slice(None) if scene.output_keep == "all" else slice(-1, None)
    with h5py.File(tmp, "w") as f:
        f["t"] = result.t[0][keep]
        f["tau"] = result.tau[keep]
        f["nodes"] = result.nodes[:, keep]
        f["frames_d1"] = result.d1[:, keep]
        f["quaternions"] = result.p[:, keep]
        if scene.output_forces:
            f["forces"] = result.forces[:, keep]
            f["forces"].attrs["components"] = "f_0x f_0y f_0z f_Nx f_Ny f_Nz"
        f["initial_quaternions"] = initial_p
        write_settle(f, result)
        write_run_info(f, scene, result, STATUS_MESSAGES3D)
        f.attrs.update({"dimension": 3, "solver": result.info["solver"], "twist_bc": result.info["twist_bc"]})
        write_classes(f, result.tau, None, result.status, nodes=result.nodes, d1=result.d1,
                      settle_nodes=getattr(result, "settle_nodes", None), settle_tau=getattr(result, "settle_tau", None))
        describe(f, ("run",), scene.n_segments)          # dimension scales and units, as 2D stores
        add_checksums(f)


SETTLE_DATASETS = ("settle_q", "settle_nodes")     # 2D: the state (N+2); 3D: the nodes (N+1, 3)


def write_settle(f, result) -> None:
    """The settle state of a batch result, with its time in the attribute 'tau'
    (``classify.SETTLE_TAU``): /settle_q (runs, N+2) of a 2D one (``BatchResult.settle_q``),
    /settle_nodes (runs, N+1, 3) of a 3D one (``BatchResult3D.settle_nodes``); nothing for a result
    without it."""
    for name in SETTLE_DATASETS:
        if getattr(result, name, None) is not None:
            f[name] = getattr(result, name)
            f[name].attrs["tau"] = float(result.settle_tau)


def record_nodes(q) -> np.ndarray:
    """/nodes (runs, n_times, N+1, 2) of records q (runs, n_times, N+2) of a store (float64, L):
    ``diagnostics.nodes``, computed run by run on the host from the stored records, so that
    run, batch and merged stores hold the same bits."""
    from .diagnostics import nodes

    return nodes(q)


UNITS = {"t": "eta_perp L^4 / E_b", "nodes": "L", "tau": "t / t_final", "q": "L (x_1, y_1), rad (theta_1, alpha_j)",
         "forces": "E_b / L^2", "initial_q": "L (x_1, y_1), rad (theta_1, alpha_j)",
         "settle_q": "L (x_1, y_1), rad (theta_1, alpha_j)", "settle_nodes": "L", "grid": "t / t_final",
         "status": "code (attribute codes)", "class": "code (attribute codes)", "newton_max": "iterations",
         "quaternions": "unit quaternion (w, x, y, z)", "initial_quaternions": "unit quaternion (w, x, y, z)",
         "frames_d1": "unit vector", "features/twist": "turns"}


def describe(f, lead: tuple, n: int) -> None:
    """Make a store self-describing: HDF5 dimension scales with labels on every record dataset and
    a 'units' attribute (``UNITS``).  lead: the names of the leading dimensions, ("run",) for a run
    store, ("point", "run") for a sweep store (whose /coords/<axis> (P,) are scales of "point"); the
    record axis is "tau" (the /tau dataset), the last "component" (/component: x_1, y_1, theta_1,
    alpha_2..alpha_N) or "force_component" (/force_component: f_0x, f_0y, f_Nx, f_Ny); 3D stores
    (/quaternions, /frames_d1 instead of /q) have "link" (1..N), "quaternion_component" (w, x, y, z)
    and six force components; /nodes has
    the axes (lead, "tau", "node", "node_component"): /node (N+1,) = 1..N+1 and /node_component
    (x, y[, z]) ("component" names the record axis of /q already, so the space axis has its own)."""
    rec = "q" if "q" in f else "quaternions"            # 2D or 3D records
    shape = f[rec].shape
    scales = {}
    for i, name in enumerate(lead):
        if name not in f:
            f[name] = np.arange(shape[i])
        scales[name] = f[name]
    if "force_component" not in f:
        if rec == "q":
            f["component"] = np.array(["x_1", "y_1", "theta_1"] + [f"alpha_{j}" for j in range(2, n + 1)],
                                      dtype=h5py.string_dtype())
            f["force_component"] = np.array(["f_0x", "f_0y", "f_Nx", "f_Ny"], dtype=h5py.string_dtype())
        else:                                            # 3D: quaternions and frames per link
            f["link"] = np.arange(1, n + 1)
            f["quaternion_component"] = np.array(["w", "x", "y", "z"], dtype=h5py.string_dtype())
            f["force_component"] = np.array(["f_0x", "f_0y", "f_0z", "f_Nx", "f_Ny", "f_Nz"],
                                            dtype=h5py.string_dtype())
    scales.update(tau=f["tau"], force_component=f["force_component"])
    scales.update({k: f[k] for k in ("component", "link", "quaternion_component") if k in f})
    if "nodes" in f:
        if "node" not in f:
            f["node"] = np.arange(1, f["nodes"].shape[-2] + 1)
            f["node_component"] = np.array(["x", "y", "z"][:f["nodes"].shape[-1]], dtype=h5py.string_dtype())
        scales.update(node=f["node"], node_component=f["node_component"])
    for name, ds in scales.items():
        ds.make_scale(name)

    def attach(ds, names):
        for i, name in enumerate(names):
            ds.dims[i].label = name
            ds.dims[i].attach_scale(scales[name])
            if name == "point" and "coords" in f:
                for c in f["coords"].values():
                    ds.dims[i].attach_scale(c)
    if rec == "q":
        attach(f["q"], lead + ("tau", "component"))
    else:
        attach(f["quaternions"], lead + ("tau", "link", "quaternion_component"))
        attach(f["frames_d1"], lead + ("tau", "link", "node_component"))
    if "forces" in f:
        attach(f["forces"], lead + ("tau", "force_component"))
    if "nodes" in f:
        attach(f["nodes"], lead + ("tau", "node", "node_component"))
    if "settle_nodes" in f:
        attach(f["settle_nodes"], lead + ("node", "node_component"))
    if "t" in f and f["t"].ndim == 1:
        attach(f["t"], ("tau",))
    for key in ("status", "newton_max", "class", "status_message"):
        if key in f:
            attach(f[key], lead)
    for key in ("initial_q", "settle_q"):
        if key in f:
            attach(f[key], lead + ("component",))
    for ds in (f["features"].values() if "features" in f else ()):
        attach(ds, lead)
    for key, unit in UNITS.items():
        if key in f:
            f[key].attrs["units"] = unit


def open_xarray(path, *, lazy: bool | None = None):
    """The store as an ``xarray.Dataset``, lazily (dask) where dask is installed: ``xarray_store``."""
    from .xarray_store import open_xarray as open_ds

    return open_ds(path, lazy=lazy)


def class_datasets(tau, q, status, contact=None, nodes=None, d1=None, settle_q=None, settle_tau=None,
                   settle_nodes=None) -> dict:
    """{'class': codes, 'features/<name>': values} of the records q (runs, n_times, N+2) with
    status (runs,) (``classify.classify``; contact: the scene's (range, strength) for the
    contact-aware class, or None): what a store holds per run, for ``write_classes`` and the
    batch-by-batch merge of ``sweep.assemble``.  nodes: the records' /nodes (runs, n_times, N+1,
    dim); with dim 3 the classes and features are the 3D ones (``topology.classify``: writhe,
    knot_determinant, n_crossings_projected, ...), q is then not used; d1 (runs, n_times, N, 3), the
    frame vectors of 3D records, adds 'features/twist' (turns) of the final shape.  settle_q (runs,
    N+2): the state at ``settle_tau`` (default ``classify.SETTLE_TAU``; /settle_q): the 2D class is
    then that of (settle state, final record) (``classify.settle_records``), whatever records q
    holds; None: of q's last two records (stores of older versions).  settle_nodes (runs, N+1, 3):
    the same for the 3D classes (the nodes at ``settle_tau``, /settle_nodes)."""
    from .classify import classify
    from .topology import classify as classify_3d

    if nodes is not None and np.shape(nodes)[-1] == 3:
        if settle_nodes is not None:            # (settle state, final record), as in 2D
            from .classify import SETTLE_TAU
            x = np.asarray(nodes, dtype=np.float64)
            tau = np.array([SETTLE_TAU if settle_tau is None else float(settle_tau), float(np.asarray(tau)[-1])])
            cls, feats = classify_3d(tau, np.stack([np.asarray(settle_nodes, dtype=np.float64), x[:, -1]], axis=1),
                                     status)
        else:
            cls, feats = classify_3d(tau, nodes, status)
        if d1 is not None:                      # twist Tw (turns) of the final open ribbon (nodes, d1)
            from .topology import twist
            last, dl = np.asarray(nodes)[:, -1], np.asarray(d1)[:, -1]
            ok = np.all(np.isfinite(last), axis=(1, 2)) & np.all(np.isfinite(dl), axis=(1, 2))
            with np.errstate(invalid="ignore", divide="ignore"):
                feats["twist"] = np.where(ok, twist(last, dl, closed=False), np.nan)
    else:
        if settle_q is not None:
            from .classify import SETTLE_TAU, settle_records
            tau, q = settle_records(tau, q, settle_q, SETTLE_TAU if settle_tau is None else settle_tau)
        cls, feats = classify(tau, q, status, contact_range=None if contact is None else contact[0])
    return {"class": cls, **{f"features/{k}": v for k, v in feats.items()}}


def write_classes(h, tau, q, status, contact=None, nodes=None, d1=None, settle_q=None, settle_tau=None,
                  settle_nodes=None) -> None:
    """/class (runs,) final-shape codes (attribute 'codes': ``classify.CLASS_CODES``) and
    /features/* (``class_datasets``) of a run store, into the open HDF5 file ``h``."""
    from .classify import CLASS_CODES

    for key, v in class_datasets(tau, q, status, contact, nodes, d1, settle_q, settle_tau, settle_nodes).items():
        h[key] = np.asarray(v)
    h["class"].attrs["codes"] = json.dumps(CLASS_CODES)


def read(path) -> dict:
    """The store as a dict of numpy arrays (+ 'scene' and 'attrs' dicts)."""
    with h5py.File(path, "r") as f:
        out = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
        out["scene"] = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["scene"].attrs.items()}
        out["attrs"] = dict(f.attrs)
    return out


def scene_of(path):
    """The Scene a run store was made from (its /scene attributes; "" stands for None)."""
    return scene_from_attrs(read(path)["scene"])


def scene_from_attrs(attrs: dict):
    """The Scene of a run store's /scene attributes (``"" stands for None``)."""
    from .scene import Scene, scene_fields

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


def datasets(path) -> dict:
    """{'/name': array} of every dataset of an HDF5 file (groups walked: /features/*, ...)."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out["/" + name] = obj[()]
        f.visititems(visit)
    return out


def fingerprint(path) -> dict:
    """{'/name': (dtype, shape, content)} of every dataset of an HDF5 file, bit for bit: the raw
    bytes of numeric data (NaN payloads included), the values of strings (``datasets``).  Two
    stores are identical in every dataset when their fingerprints are equal."""
    return {k: (v.dtype, v.shape, v.tolist() if v.dtype == object else v.tobytes())
            for k, v in ((k, np.asarray(v)) for k, v in datasets(path).items())}


def compare(a, b) -> list[str]:
    """Names of the datasets that differ between two stores (content, dtype or shape; NaN equal to
    NaN), or that only one of them holds: q, forces, status, newton_max, class, features/*, ... ."""
    return compare_datasets(datasets(a), datasets(b), a, b)


def compare_datasets(da: dict, db: dict, a="a", b="b") -> list[str]:
    """``compare`` of two {'/name': array} dicts (``datasets``); a, b name them in the messages."""
    differ = []
    for name in sorted(set(da) | set(db)):
        if name not in da or name not in db:
            differ.append(f"{name} (only in {a if name in da else b})")
            continue
        x, y = np.asarray(da[name]), np.asarray(db[name])
        if x.shape != y.shape or x.dtype.kind != y.dtype.kind:
            differ.append(name)
        elif x.dtype.kind in "fc":
            if not np.array_equal(x, y, equal_nan=True):
                differ.append(name)
        elif not np.array_equal(x, y):
            differ.append(name)
    return differ
