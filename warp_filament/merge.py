"""The merged store of a sweep, DIR/sweep.h5, written batch by batch.

A batch's content (``content``: the arrays its batch file holds, ``read``: the same from the file)
is merged into the open store in batch order (``Merged.add``): classified on its own
(``store.class_datasets``, from the batch's settle state and final record), its 2D node positions
computed point by point (``store.record_nodes``), written into chunked (P, R, ...) datasets and
hashed as written (``store.StreamedChecksum``); ``Merged.finish`` adds the attributes, the dimension
scales and the checksums.  ``sweep.run_sweep`` merges each batch it computes from memory, in a
helper thread, while the device computes the next one; ``sweep.assemble`` merges the batch files of
a folder.  Both give the same bits: a batch's values do not depend on where they come from, and
every feature of a run depends on that run alone.
"""
from __future__ import annotations

import json
import math

import h5py
import numpy as np

from . import __version__, provenance
from .scene import SceneError

CHUNK_BYTES = 4 << 20      # target size of one HDF5 chunk of the merged store's record datasets


def record_arrays(r) -> dict:
    """Name -> per-run record array (runs, n_times, ...) of a batch result: 2D /q (N+2) and /forces
    (4); 3D /quaternions (N, 4), /nodes (N+1, 3), /frames_d1 (N, 3) and /forces (6)."""
    if hasattr(r, "q"):
        return {"q": r.q, "forces": r.forces}
    return {"quaternions": r.p, "nodes": r.nodes, "frames_d1": r.d1, "forces": r.forces}


def content(pi, ri, r, records: int | None = None) -> dict:
    """What the batch file of result ``r`` holds, as arrays (no copies): 'point', 'run' (n,), 'tau'
    (every record's grid time), the record arrays (``record_arrays``) of the last ``records`` records
    (None: all), the settle state ('settle_q' (n, N+2), 3D 'settle_nodes' (n, N+1, 3)), 'status',
    'newton_max' (n,); 'attrs': settle_tau, device, device_name, wall_s (s), steps_total."""
    from .store import SETTLE_DATASETS

    keep = slice(None) if records is None else slice(-records, None)
    c = {"point": pi, "run": ri, "tau": r.tau, **{name: v[:, keep] for name, v in record_arrays(r).items()}}
    c.update({name: getattr(r, name) for name in SETTLE_DATASETS if getattr(r, name, None) is not None})
    c.update(status=r.status, newton_max=r.newton_max)
    c["attrs"] = {"settle_tau": None if r.settle_tau is None else float(r.settle_tau), "device": r.device,
                  "device_name": provenance.device_name(r.device), "wall_s": r.wall_s,
                  "steps_total": r.info["steps_total"]}
    return c


def read(path) -> dict:
    """``content`` of the batch file ``path``."""
    from .store import SETTLE_DATASETS

    c = {}
    with h5py.File(path, "r") as hb:
        for name in hb:
            if isinstance(hb[name], h5py.Dataset):
                c[name] = hb[name][()]
        settle = [name for name in SETTLE_DATASETS if name in hb]
        attrs = {k: hb.attrs[k] for k in ("device", "wall_s", "steps_total") if k in hb.attrs}
        attrs["device"] = str(attrs["device"])
        attrs["device_name"] = str(hb.attrs.get("device_name", attrs["device"]))
        attrs["settle_tau"] = float(hb[settle[0]].attrs["tau"]) if settle else None
    c["attrs"] = attrs
    return c


def store_tau(sweep, tau) -> np.ndarray:
    """The record times of the merged store's batch records (the last records a batch file holds:
    ``sweep.batch_records``), from a batch's 'tau' (every record's grid time): the uniform records
    of ``output.times`` stored as exactly linspace(0, 1, times)."""
    from .sweep import batch_records

    uniform = np.linspace(0.0, 1.0, sweep.scene.output_times)
    tau = np.array(tau if tau is not None else uniform, dtype=np.float64)
    tau[np.searchsorted(tau, uniform - 1e-12)] = uniform
    held = len(tau) if batch_records(sweep) is None else batch_records(sweep)
    return tau[-held:]


class Merged:
    """The merged store being written into the open h5py file ``h``: batches in batch order
    (``add``), then ``finish``.  Datasets are made at the first batch (its 'tau' sets the records)."""

    def __init__(self, sweep, h):
        self.sweep, self.h = sweep, h
        self.three = sweep.scene.dimension == 3
        self.first = "quaternions" if self.three else "q"
        self.settle_name = "settle_nodes" if self.three else "settle_q"
        self.keep = slice(None) if sweep.scene.output_keep == "all" else slice(-1, None)   # output.keep
        self.targets, self.sums, self.devices, self.names = None, {}, set(), {}

    def _create(self, tau_b: np.ndarray) -> None:
        """The point, axis and record datasets (P, R, n_times, ...) for batch records at ``tau_b``."""
        from .store import StreamedChecksum

        sw, h = self.sweep, self.h
        pts = sw.points
        P, R, n = len(pts), sw.runs_per_point, sw.scene.n_segments
        self.tau_b, self.held = tau_b, len(tau_b)
        nt = len(tau_b[self.keep])
        h["points"] = pts
        h["points"].attrs["axes"] = json.dumps(sw.names)
        for k, v in sw.axes.items():
            h[f"axes/{k}"] = v
        for j, k in enumerate(sw.names):                          # each axis as a coordinate of point
            h[f"coords/{k}"] = pts[:, j]
        h["tau"] = tau_b[self.keep]

        def chunked(name, lead, width):
            rows = int(min(R, max(1, CHUNK_BYTES // (math.prod(lead + width) * 8))))
            return h.create_dataset(name, (P, R, *lead, *width), dtype=np.float64, fillvalue=np.nan,
                                    chunks=(1, rows, *lead, *width))   # no compression: gzip saved 20 % at 1/10 the speed
        self.widths = ({"quaternions": (n, 4), "nodes": (n + 1, 3), "frames_d1": (n, 3), "forces": (6,)} if self.three
                       else {"q": (n + 2,), "forces": (4,), "nodes": (n + 1, 2)})
        self.targets = {name: chunked(name, (nt,), w) for name, w in self.widths.items()}
        self.targets[self.settle_name] = chunked(self.settle_name, (), (n + 1, 3) if self.three else (n + 2,))
        self.targets["status"] = h.create_dataset("status", (P, R), dtype=np.int32, fillvalue=-1)
        self.targets["newton_max"] = h.create_dataset("newton_max", (P, R), dtype=np.int32, fillvalue=0)
        self.sums = {name: StreamedChecksum(d) for name, d in self.targets.items()}

    def add(self, b: int, c: dict) -> None:
        """Merge batch ``b`` (``content``): its classes and features, records, settle states, status."""
        from .store import class_datasets

        if self.targets is None:
            self._create(store_tau(self.sweep, c.get("tau")))
        if c[self.first].shape[1] != self.held:
            raise SceneError(f"batch {b} has {c[self.first].shape[1]} records, {self.held} expected: "
                             "batch files of different versions; use another --out")
        if self.settle_name not in c:
            raise SceneError(f"batch {b} has no /{self.settle_name}: a batch file of an older version; "
                             "run the sweep again (its resume computes such batches anew)")
        a = c["attrs"]
        self.devices.add(a["device"])
        self.names[a["device"]] = a["device_name"]
        st, sq = c["status"], c[self.settle_name]
        if self.three:                                           # 3D batches carry their nodes
            feats = class_datasets(self.tau_b, None, st, None, c["nodes"], d1=c["frames_d1"],
                                   settle_tau=a["settle_tau"], settle_nodes=sq)
        else:
            feats = class_datasets(self.tau_b, c["q"], st, self.sweep.scene.contact, None, settle_q=sq,
                                   settle_tau=a["settle_tau"])
        self.targets[self.settle_name].attrs["tau"] = a["settle_tau"]
        for key, v in feats.items():
            if key not in self.targets:                          # class and features, (P, R) each
                self._feature(key, np.asarray(v).dtype)
        self._write(c, feats)

    def _feature(self, key: str, dtype) -> None:
        from .store import StreamedChecksum

        sw = self.sweep
        self.targets[key] = self.h.create_dataset(key, (len(sw.points), sw.runs_per_point), dtype=dtype)
        self.sums[key] = StreamedChecksum(self.targets[key])

    def _write(self, c: dict, feats: dict) -> None:
        """Write a batch's runs point by point (a batch is a contiguous range of (point, run)), in C
        order, each part hashed as written; 2D nodes computed here from the kept /q of the point."""
        from .store import record_nodes

        pi, ri, R = c["point"], c["run"], self.sweep.runs_per_point
        stored = [name for name in self.widths if name in c]
        starts = np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]])
        for lo, hi in zip(starts, np.r_[starts[1:], len(pi)]):
            p, r0 = int(pi[lo]), int(ri[lo])
            r1 = r0 + (hi - lo)
            parts = {name: c[name][lo:hi, self.keep] for name in stored}
            if not self.three:
                parts["nodes"] = record_nodes(parts["q"])
            parts[self.settle_name] = c[self.settle_name][lo:hi]
            parts.update(status=c["status"][lo:hi], newton_max=c["newton_max"][lo:hi],
                         **{key: np.asarray(v)[lo:hi] for key, v in feats.items()})
            for name, v in parts.items():
                self.targets[name][p, r0:r1] = v
                self.sums[name].add(p * R + r0, v)

    def finish(self, first_step: float) -> None:
        """Codes, root attributes (definition, versions, devices, first step), provenance, dimension
        scales and units (``store.describe``) and the checksums."""
        import warp as wp

        from .classify import CLASS_CODES
        from .store import add_checksums, describe

        sw, h = self.sweep, self.h
        if self.three:
            from .engine3d import STATUS_MESSAGES3D as codes
        else:
            from .engine import STATUS_MESSAGES as codes
        h["status"].attrs["codes"] = json.dumps(codes)
        h["class"].attrs["codes"] = json.dumps(CLASS_CODES)
        h.attrs.update({"sweep_digest": sw.digest, "definition": json.dumps(sw.definition, default=str),
                        "warp_filament_version": __version__, "warp_version": wp.config.version,
                        "devices": json.dumps(sorted(self.devices)), "first_step": first_step,
                        "runs_per_point": sw.runs_per_point, "scene_json": json.dumps(sw.scene.to_dict())})
        provenance.write(h, self.names)
        describe(h, ("point", "run"), sw.scene.n_segments)
        add_checksums(h, {name: s.digest() for name, s in self.sums.items()})
