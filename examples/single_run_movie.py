"""One ensemble at Bu = 50 (the loop regime): its classes, a movie of run 0's shapes and the end
forces of every run.

    python examples/single_run_movie.py --out out/bu50                 # seconds on one CPU core
    python examples/single_run_movie.py --out /tmp/toy --toy            # tests

The same from the command line:

    warp-filament run sweeps/demo.toml --out bu50.h5 --set drive.bu=50 --set ensemble.runs=4
    warp-filament plot movie bu50.h5 --run 0 --out bu50.gif
    warp-filament plot forces bu50.h5 --out forces.png
"""
import argparse
from pathlib import Path

from warp_filament import Scene, quiet, run_to_store, summarise
from warp_filament.plots import forces, plot
from warp_filament.summary import format_summary

FULL = dict(bu=50.0, n_segments=30, runs=4, output_times=41)
TOY = dict(bu=50.0, n_segments=10, runs=2, steps=200, growth_m=8, output_times=5)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/bu50", help="output folder (run.h5, movie.gif, forces.png)")
    p.add_argument("--toy", action="store_true", help="tiny sizes, for the tests")
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda if present)")
    a = p.parse_args()
    quiet.init()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    result, store = run_to_store(Scene(**(TOY if a.toy else FULL)), out / "run.h5", device=a.device,
                                 overwrite=True)
    print(format_summary(summarise(store)))
    plot("movie", store, out / "movie.gif", run=0)       # one frame per record, time and class shown
    forces(store, out / "forces.png")
    print(f"-> {store}, {out / 'movie.gif'}, {out / 'forces.png'}")


if __name__ == "__main__":
    main()
