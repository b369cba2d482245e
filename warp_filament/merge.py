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
import os
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import h5py
import numpy as np

from . import __version__, provenance
from .scene import SceneError

CHUNK_BYTES = 4 << 20      # target size of one HDF5 chunk of the merged store's record datasets
BLOCK_RUNS = 1024          # runs classified together (each run's features depend on that run alone)
WORKERS = max(1, min(8, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))


def record_arrays(r) -> dict:
    """Name -> per-run record array (runs, n_times, ...) of a batch result: 2D /q (N+2) and /forces
    (4); 3D /quaternions (N, 4), /nodes (N+1, 3), /frames_d1 (N, 3) and /forces (6)."""
    if hasattr(r, "q"):
        return {"q": r.q, "forces": r.forces}
    return {"quaternions": r.p, "nodes": r.nodes, "frames_d1": r.d1, "forces": r.forces}


def content(pi, ri, r, records: int | None = None) -> dict:
    """What the batch file of result ``r`` holds, as arrays (no copies): 'point', 'run' (n,), 'tau'
    (the grid times of r's records), the record arrays (``record_arrays``) of the last ``records`` records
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
    ``sweep.batch_records``), from a batch's 'tau' (the grid times of its records; every record's in
    files of earlier versions): the uniform records of ``output.times`` stored as exactly
    linspace(0, 1, times)."""
    from .sweep import batch_records

    uniform = np.linspace(0.0, 1.0, sweep.scene.output_times)
    tau = np.array(tau if tau is not None else uniform, dtype=np.float64)
    at = np.minimum(np.searchsorted(tau, uniform - 1e-12), len(tau) - 1)
    on = np.abs(tau[at] - uniform) <= 1e-9               # the records of the file among the uniform ones
    tau[at[on]] = uniform[on]
    held = len(tau) if batch_records(sweep) is None else batch_records(sweep)
    return tau[-held:]


def _blocks(pi: np.ndarray, size: int) -> list[tuple[int, int]]:
    """Row ranges [lo, hi) of a batch with point indices ``pi`` (n,), of at most ``size`` runs
    each, cut at point boundaries (a point of more than ``size`` runs in pieces of ``size``)."""
    edges = [*np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]]).tolist(), len(pi)]
    out, lo = [], 0
    for a, b in zip(edges[:-1], edges[1:]):
        if b - lo > size and a > lo:              # the point does not fit in the open block
            out.append((lo, a))
            lo = a
        while b - lo > size:
            out.append((lo, lo + size))
            lo += size
    if lo < len(pi):
        out.append((lo, len(pi)))
    return out


def _pieces(pi, ri, R: int, lo: int, hi: int) -> list[tuple[int, int]]:
    """Row ranges [i, j) of rows lo:hi written at once: runs of whole points (run 0 to R - 1 of
    consecutive points), or the part of one point that the rows hold."""
    cuts = [*(lo + np.flatnonzero(np.r_[True, pi[lo + 1:hi] != pi[lo:hi - 1]])).tolist(), hi]
    out = []
    for i, j in zip(cuts[:-1], cuts[1:]):
        whole = ri[i] == 0 and j - i == R
        if whole and out and out[-1][2]:
            out[-1] = (out[-1][0], j, True)       # joins the whole points before it
        else:
            out.append((i, j, whole))
    return [(i, j) for i, j, _ in out]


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
            most = max(1, CHUNK_BYTES // (math.prod(lead + width) * 8))     # runs in CHUNK_BYTES
            rows = -(-R // -(-R // most))        # a point's runs split evenly: a point's write fills whole chunks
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
        """Merge batch ``b`` (``content``): its classes and features, records, settle states, status.
        Blocks of BLOCK_RUNS runs are classified (and their 2D nodes computed) by WORKERS threads,
        at most WORKERS + 1 blocks ahead of the writes; the writes go in C order, each part hashed
        by one more thread in the same order."""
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
        self.targets[self.settle_name].attrs["tau"] = a["settle_tau"]
        blocks = _blocks(c["point"], BLOCK_RUNS)
        with ThreadPoolExecutor(WORKERS, "merge-classify") as pool, ThreadPoolExecutor(1, "merge-hash") as hasher:
            ahead, hashed = deque(), []
            for k, (lo, hi) in enumerate(blocks):
                while len(ahead) < WORKERS + 1 and k + len(ahead) < len(blocks):
                    ahead.append(pool.submit(self._derived, c, *blocks[k + len(ahead)]))
                self._write(c, lo, hi, *ahead.popleft().result(), hasher, hashed)
            for fu in hashed:
                fu.result()

    def _derived(self, c: dict, lo: int, hi: int) -> tuple[dict, np.ndarray | None]:
        """(classes and features (``store.class_datasets``), 2D nodes of the kept records
        (``store.record_nodes``; None in 3D)) of the runs lo:hi of batch content ``c``."""
        from .store import class_datasets, record_nodes

        a, st, sq = c["attrs"], c["status"][lo:hi], c[self.settle_name][lo:hi]
        if self.three:                                           # 3D batches carry their nodes
            return class_datasets(self.tau_b, None, st, None, c["nodes"][lo:hi], d1=c["frames_d1"][lo:hi],
                                  settle_tau=a["settle_tau"], settle_nodes=sq), None
        feats = class_datasets(self.tau_b, c["q"][lo:hi], st, self.sweep.scene.contact, None, settle_q=sq,
                               settle_tau=a["settle_tau"])
        return feats, record_nodes(c["q"][lo:hi, self.keep])

    def _feature(self, key: str, dtype) -> None:
        from .store import StreamedChecksum

        sw = self.sweep
        self.targets[key] = self.h.create_dataset(key, (len(sw.points), sw.runs_per_point), dtype=dtype)
        self.sums[key] = StreamedChecksum(self.targets[key])

    def _write(self, c: dict, lo: int, hi: int, feats: dict, nodes, hasher, hashed: list) -> None:
        """Write the runs lo:hi of a batch (a batch is a contiguous range of (point, run)) in C order:
        consecutive whole points in one write, a part of a point in one; each part's hash is queued
        on ``hasher`` (futures appended to ``hashed``)."""
        for key, v in feats.items():
            if key not in self.targets:                          # class and features, (P, R) each
                self._feature(key, np.asarray(v).dtype)
        pi, ri, R = c["point"], c["run"], self.sweep.runs_per_point
        stored = [name for name in self.widths if name in c]
        for i, j in _pieces(pi, ri, R, lo, hi):
            p, r0, whole = int(pi[i]), int(ri[i]), ri[i] == 0 and (j - i) % R == 0
            parts = {name: c[name][i:j, self.keep] for name in stored}
            if nodes is not None:
                parts["nodes"] = nodes[i - lo:j - lo]
            parts[self.settle_name] = c[self.settle_name][i:j]
            parts.update(status=c["status"][i:j], newton_max=c["newton_max"][i:j],
                         **{key: np.asarray(v)[i - lo:j - lo] for key, v in feats.items()})
            for name, v in parts.items():
                if whole:                                        # points p .. p + k - 1, all their runs
                    self.targets[name][p:p + (j - i) // R] = v.reshape((j - i) // R, R, *v.shape[1:])
                else:
                    self.targets[name][p, r0:r0 + (j - i)] = v
                hashed.append(hasher.submit(self.sums[name].add, p * R + r0, v))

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
