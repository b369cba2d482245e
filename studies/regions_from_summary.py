"""Region map over (Bu, a) (paper Fig. 6 right) from a class summary JSON of ``studies/phase_summary.py``,
when only the summary is at hand, not the sweep store:

    python studies/regions_from_summary.py SUMMARY.json --png docs/fig6_right_full_regions_gpu.png

Feeds docs/results.md ("The full right panel on the GPU").
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from warp_filament.classify import CLASS_NAMES
from warp_filament.plots import REGION_P_MIN, regions_map


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("summary")
    p.add_argument("--png", required=True)
    p.add_argument("--p-min", type=float, default=REGION_P_MIN)
    a = p.parse_args(argv)
    with open(a.summary) as f:
        d = json.load(f)
    if sorted(d["axes"]) != ["a", "bu"]:
        raise SystemExit(f"{a.summary}: the region map needs a sweep over exactly (bu, a), not {d['axes']}")
    rows = d["rows"]
    counts = np.array([[r[c][0] for c in CLASS_NAMES] for r in rows])
    regions_map([r["bu"] for r in rows], [r["a"] for r in rows], counts, a.png, a.p_min)
    print(f"{len(rows)} points -> {a.png}")


if __name__ == "__main__":
    main()
