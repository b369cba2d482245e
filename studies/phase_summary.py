"""Class frequencies per sweep point with Wilson intervals, from a sweep store, as JSON + a figure.

    python studies/phase_summary.py out/fig6/sweep.h5 --json out/fig6/summary.json --png out/fig6/classes.png
Feeds docs/results.md (the class-frequency tables and figures of the Fig. 6 sections).
"""
from __future__ import annotations

import argparse
import json

import h5py
import numpy as np

from warp_filament.classify import CLASS_CODES, store_class_names
from warp_filament.stats import class_frequencies


def summarise(path):
    with h5py.File(path, "r") as f:
        pts = f["points"][()]
        axes = json.loads(f["points"].attrs["axes"])
        cls = f["class"][()]
        status = f["status"][()]
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
        names = store_class_names(f)
    fr = class_frequencies(cls, n_classes=max(CLASS_CODES.values()) + 1)
    rows = []
    for i, p in enumerate(pts):
        row = {name: float(v) for name, v in zip(axes, p)}
        row["runs"] = int(fr.n[i])
        row["failed"] = int(np.count_nonzero(status[i]))
        for c in names:
            j = CLASS_CODES[c]
            row[c] = [int(fr.counts[i, j]), float(fr.fractions[i, j]), float(fr.low[i, j]), float(fr.high[i, j])]
        rows.append(row)
    return axes, rows, attrs


def main():
    p = argparse.ArgumentParser()
    p.add_argument("store")
    p.add_argument("--json", default=None)
    p.add_argument("--png", default=None)
    a = p.parse_args()
    axes, rows, attrs = summarise(a.store)
    for r in rows:
        print(" ".join(f"{k}={v}" if not isinstance(v, list) else f"{k}={v[0]}" for k, v in r.items()))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"axes": axes, "rows": rows, "attrs": attrs}, f, indent=1, default=str)
    if a.png:
        from warp_filament.plots import classes
        classes(a.store, a.png)


if __name__ == "__main__":
    main()
