"""Shape statistics along Bu (a small version of the paper's Fig. 6, left): a sweep over Bu, its
class table (counts, fractions, 95 % Wilson intervals) and the class-fraction plot.

    python examples/shape_statistics.py --out out/shape_stats          # seconds on one CPU core
    python examples/shape_statistics.py --out /tmp/toy --toy            # seconds (tests)

The same from the command line:

    warp-filament sweep sweeps/fig6_small.toml --out out/fig6_small \\
        --set sweep.runs_per_point=24 --set 'sweep.axes.bu={log = [1, 1000, 6]}'
    warp-filament summary out/fig6_small
    warp-filament plot classes out/fig6_small/sweep.h5 --out classes.png
"""
import argparse
import os
from pathlib import Path

from warp_filament import quiet, summarise
from warp_filament.plots import classes
from warp_filament.summary import format_summary
from warp_filament.sweep import run_sweep, sweep_from_dict

FULL = {"filament": {"n_segments": 30}, "output": {"times": 51},
        "sweep": {"runs_per_point": 24, "batch_runs": 96, "axes": {"bu": {"log": [1.0, 1000.0, 6]}}}}
TOY = {"filament": {"n_segments": 10}, "integrator": {"uniform_steps": 200, "growth_m": 8}, "output": {"times": 5},
       "sweep": {"runs_per_point": 3, "axes": {"bu": [5.0, 50.0]}}}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/shape_stats", help="output folder (batch files, sweep.h5, plots)")
    p.add_argument("--toy", action="store_true", help="tiny sizes, for the tests")
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda if present)")
    a = p.parse_args()
    quiet.init()                                     # no Warp banner or module lines
    sweep = sweep_from_dict(TOY if a.toy else FULL)
    store = run_sweep(sweep, a.out, device=a.device, stream=open(os.devnull, "w"))
    print(format_summary(summarise(store)))
    out = Path(a.out)
    (out / "summary.csv").write_text(format_summary(summarise(store), "csv") + "\n")
    classes(store, out / "classes.png")
    print(f"-> {store}, {out / 'summary.csv'}, {out / 'classes.png'}")


if __name__ == "__main__":
    main()
