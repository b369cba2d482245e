"""Class summaries of stores: per sweep point (or once for a run store) the count and fraction of
each final-shape class with its 95 % Wilson interval, and the unsettled and flagged counts.

``summarise(path)`` reads a run store, a sweep store (``DIR/sweep.h5`` or its folder) or a map
folder (every ``round_NN/sweep.h5``, points sorted by Bu) and returns a ``Summary``;
``format_summary(s, "table" | "csv" | "json")`` renders it.  This is what ``warp-filament
summary`` prints and what ``run``, ``sweep`` and ``map`` print when they finish.

Fractions are of all the runs of a point (unsettled runs included: "unsettled" is one of the
classes); a run is flagged when its /status is non-zero (a failed run, whose class is unsettled).
"""
from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMATS = ("table", "csv", "json")


@dataclass
class Summary:
    """Class statistics of a store.  kind: 'run', 'sweep' or 'map'; axes: the sweep axis names (empty
    for a run store); classes: the class names in column order (planar: flip, loop, knot,
    unsettled); rows: one dict per point with the axis values, 'runs', 'flagged' (non-zero /status)
    and per class {'count', 'fraction', 'low', 'high'} (fractions of all runs, 95 % Wilson)."""
    path: str
    kind: str
    axes: list
    classes: list
    rows: list = field(default_factory=list)


def store_path(path) -> Path:
    """The HDF5 store behind ``path``: the file itself, or a sweep folder's ``sweep.h5``."""
    p = Path(path)
    if p.is_dir() and (p / "sweep.h5").is_file():
        return p / "sweep.h5"
    return p


def _rows(cls, status, names, coords) -> list:
    """Rows of per-point statistics.  cls, status: (P, R) codes; coords: (P,) dicts of axis values."""
    from .classify import CLASS_CODES
    from .stats import class_frequencies

    fr = class_frequencies(cls, n_classes=max(CLASS_CODES.values()) + 1)
    rows = []
    for i, where in enumerate(coords):
        row = dict(where)
        row["runs"] = int(fr.n[i])
        for c in names:
            j = CLASS_CODES[c]
            row[c] = {"count": int(fr.counts[i, j]), "fraction": float(fr.fractions[i, j]),
                      "low": float(fr.low[i, j]), "high": float(fr.high[i, j])}
        row["flagged"] = int(np.count_nonzero(status[i]))
        rows.append(row)
    return rows


def summarise_store(path) -> Summary:
    """Summary of one run or sweep store (``Summary``); a store without /class is a ValueError."""
    import h5py

    from .classify import store_class_names

    path = store_path(path)
    with h5py.File(path, "r") as f:
        if "class" not in f:
            raise ValueError(f"{path}: holds no /class (not a store of run, sweep or rerun)")
        names = [c for c in store_class_names(f)]
        cls, status = f["class"][()], f["status"][()]
        if "points" in f:
            axes = json.loads(f["points"].attrs["axes"])
            coords = [{a: float(v) for a, v in zip(axes, p)} for p in f["points"][()]]
            kind = "sweep"
        else:
            axes, coords, kind = [], [{}], "run"
            cls, status = cls[None], status[None]
    return Summary(str(path), kind, axes, names, _rows(cls, status, names, coords))


def summarise_map(folder) -> Summary:
    """Summary of a map folder: the points of every round store (``round_NN/sweep.h5``), by Bu."""
    stores = sorted(Path(folder).glob("round_*/sweep.h5"))
    if not stores:
        raise ValueError(f"{folder}: no round_NN/sweep.h5 (not a map folder)")
    parts = [summarise_store(s) for s in stores]
    rows = sorted((r for s in parts for r in s.rows), key=lambda r: r.get("bu", 0.0))
    return Summary(str(folder), "map", parts[0].axes, parts[0].classes, rows)


def summarise(path) -> Summary:
    """Summary of a run store, a sweep store or folder, or a map folder (``summarise_store``,
    ``summarise_map``)."""
    p = Path(path)
    if p.is_dir() and not (p / "sweep.h5").is_file():
        return summarise_map(p)
    return summarise_store(p)


def _flat(s: Summary) -> tuple[list, list]:
    """(header, rows of values) of a summary, one column per axis, count, fraction and bound."""
    head = [*s.axes, "runs"]
    for c in s.classes:
        head += [f"{c}", f"{c}_fraction", f"{c}_low95", f"{c}_high95"]
    head += ["flagged"]
    out = []
    for r in s.rows:
        vals = [r[a] for a in s.axes] + [r["runs"]]
        for c in s.classes:
            vals += [r[c]["count"], r[c]["fraction"], r[c]["low"], r[c]["high"]]
        out.append(vals + [r["flagged"]])
    return head, out


def _table(s: Summary) -> str:
    """Aligned text: per class 'count  fraction [low, high]', then the flagged count."""
    head = [*s.axes, "runs", *s.classes, "flagged"]
    lines = []
    for r in s.rows:
        cells = [f"{r[a]:.4g}" for a in s.axes] + [str(r["runs"])]
        for c in s.classes:
            v = r[c]
            cells.append(f"{v['count']} {v['fraction']:.3f} [{v['low']:.3f},{v['high']:.3f}]")
        lines.append(cells + [str(r["flagged"])])
    width = [max(len(x) for x in col) for col in zip(head, *lines)]
    fmt = "  ".join(f"{{:>{w}}}" for w in width)
    title = (f"{s.kind} store {s.path}: class counts, fractions of all runs [95 % Wilson interval]"
             if s.kind != "map" else f"map {s.path}: class counts, fractions [95 % Wilson interval]")
    return "\n".join([title, fmt.format(*head), *(fmt.format(*row) for row in lines)])


def format_summary(s: Summary, fmt: str = "table") -> str:
    """The summary as an aligned table, CSV (one row per point; columns ``<class>``,
    ``<class>_fraction``, ``<class>_low95``, ``<class>_high95``) or JSON (``Summary``'s fields)."""
    if fmt == "table":
        return _table(s)
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        head, rows = _flat(s)
        w.writerow(head)
        w.writerows(rows)
        return buf.getvalue().rstrip("\n")
    if fmt == "json":
        return json.dumps({"path": s.path, "kind": s.kind, "axes": s.axes, "classes": s.classes,
                           "rows": s.rows}, indent=1)
    raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
