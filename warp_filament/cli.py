"""Command line: ``warp-filament run SCENE.toml --out FILE.h5 [--device cpu|cuda]``."""
from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="warp-filament", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="integrate a scene's ensemble and write an HDF5 store")
    r.add_argument("scene", help="scene TOML file")
    r.add_argument("--out", required=True, help="HDF5 file to write")
    r.add_argument("--device", default=None, help="cpu or cuda (default: cuda if present, else cpu)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    w = sub.add_parser("sweep", help="run (or resume) a sweep into a folder of batch files + sweep.h5")
    w.add_argument("sweep", help="sweep TOML file (a scene plus a [sweep] table)")
    w.add_argument("--out", required=True, help="output folder (resumes what it already holds)")
    w.add_argument("--device", default=None, help="cpu or cuda (default: cuda if present, else cpu)")
    _cluster_options(w)
    mp = sub.add_parser("map", help="locate coexistence zones along Bu by adaptive refinement")
    mp.add_argument("mapfile", help="TOML: a scene plus a [map] table")
    mp.add_argument("--out", required=True, help="output folder (map.json, one sweep per round)")
    mp.add_argument("--device", default=None)
    _cluster_options(mp)
    e = sub.add_parser("rerun", help="run again the scene recorded in a store, from its stored initial states")
    e.add_argument("store", help="HDF5 run store")
    e.add_argument("--out", required=True, help="HDF5 file to write")
    e.add_argument("--device", default=None, help="cpu or cuda (default: the store's device if present)")
    e.add_argument("--overwrite", action="store_true")
    g = sub.add_parser("plot", help="draw a figure from a run or sweep store")
    from .plots import KINDS
    g.add_argument("kind", choices=KINDS)
    g.add_argument("store", help="HDF5 store written by run or sweep")
    g.add_argument("--out", required=True, help="PNG file to write")
    g.add_argument("--point", type=int, default=None,
                   help="sweep store: draw the runs of this point (shapes: default one row per point)")
    sub.add_parser("bench", help="throughput benchmark (filament-steps/s); bench --help for options",
                   add_help=False)
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:
        from .benchmark import main as bench_main
        return bench_main(argv[1:])
    args = p.parse_args(argv)
    if args.cmd == "sweep":
        return _sweep(args)
    if args.cmd == "map":
        from .mapping import load_map, run_map
        from .scene import SceneError
        try:
            if args.workers is not None or args.scheduler is not None:
                from .cluster import dask_client, run_sweep_distributed
                with dask_client(args.workers, args.scheduler, args.device) as client:
                    res = run_map(load_map(args.mapfile), args.out, device=args.device,
                                  sweep_runner=lambda sw, out, stream: run_sweep_distributed(
                                      sw, out, client, device=args.device, stream=stream))
            else:
                res = run_map(load_map(args.mapfile), args.out, device=args.device)
        except (SceneError, ValueError, FileNotFoundError) as err:
            print(f"warp-filament: error: {err}", file=sys.stderr)
            return 2
        names = res["classes"]
        for b in res["boundaries"]:
            print(f"{names[str(b['class'])]} {b['event']} at Bu = {b['bu']:.4g} "
                  f"(bracket {b['bu_lo']:.4g} - {b['bu_hi']:.4g}, +- {b['half_width_log10']:.3f} in log10 Bu)")
        for z in res["coexistence"]:
            print(f"coexistence observed from Bu = {z[0]:.4g} to {z[1]:.4g}")
        print(f"-> {args.out}/map.json" + ("" if res["converged"] else "  (max_points reached: not converged)"))
        return 0
    if args.cmd == "rerun":
        return _rerun(args)
    if args.cmd == "plot":
        from .plots import plot
        try:
            plot(args.kind, args.store, args.out, point=args.point)
        except (ValueError, OSError, KeyError) as e:
            print(f"warp-filament: error: {e}", file=sys.stderr)
            return 2
        print(f"-> {args.out}")
        return 0

    from .scene import SceneError, load_scene

    try:
        scene = load_scene(args.scene)
        from .api import run_to_store

        result, path = run_to_store(scene, args.out, device=args.device, overwrite=args.overwrite,
                                    progress=True)
    except (SceneError, FileExistsError, FileNotFoundError, ValueError) as e:
        print(f"warp-filament: error: {e}", file=sys.stderr)
        return 2
    bad = int(np.count_nonzero(result.status))
    print(f"{scene.runs} runs x {result.info['steps_total']} steps on {result.device} in {result.wall_s:.2f} s "
          f"-> {path}" + (f"  ({bad} runs flagged: see /status_message)" if bad else ""))
    return 0


def _cluster_options(parser) -> None:
    """--workers / --scheduler: run the batches on Dask distributed workers (warp_filament.cluster)."""
    def workers(value):
        from .cluster import parse_workers
        try:
            return parse_workers(value)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--workers", type=workers, default=None, metavar="K|auto",
                   help="start a local Dask cluster of K worker processes, one Warp device each "
                        "(auto: one per GPU, else one per CPU core); needs pip install '.[cluster]'")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the batches on the workers of an existing Dask scheduler "
                        "(tcp://host:8786, or its --scheduler-file)")


def _rerun(args) -> int:
    """Reproduce a store: same scene, same initial states (kept in /initial_q), same grid."""
    import tempfile
    from pathlib import Path

    from . import store
    from .api import run_to_store
    from .scene import Scene, SceneError

    try:
        d = store.read(args.store)
        scene = store.scene_of(args.store)
        device = args.device or str(d["attrs"].get("device", "")) or None
        tmp = Path(tempfile.mkdtemp()) / "q0.npy"
        np.save(tmp, d["initial_q"])
        first = scene.first_step
        if first is None:                     # keep the original grid: its first step is in /grid
            first = float(d["grid"][1])
        again = Scene(**{**scene.to_dict(), "initial_file": str(tmp), "first_step": first})
        result, path = run_to_store(again, args.out, device=device, overwrite=args.overwrite)
    except (SceneError, FileExistsError, FileNotFoundError, ValueError, KeyError) as e:
        print(f"warp-filament: error: {e}", file=sys.stderr)
        return 2
    same = np.array_equal(result.q, d["q"], equal_nan=True)
    print(f"-> {path}  ({'identical to' if same else 'differs from'} {args.store})")
    return 0 if same else 1


def _sweep(args) -> int:
    from .scene import SceneError
    from .sweep import load_sweep, run_sweep

    try:
        sw = load_sweep(args.sweep)
        print(f"sweep: {len(sw.points)} points x {sw.runs_per_point} runs, batches of {sw.batch_runs}",
              file=sys.stderr)
        if args.workers is not None or args.scheduler is not None:
            from .cluster import dask_client, run_sweep_distributed
            with dask_client(args.workers, args.scheduler, args.device) as client:
                path = run_sweep_distributed(sw, args.out, client, device=args.device)
        else:
            path = run_sweep(sw, args.out, device=args.device)
    except (SceneError, ValueError, FileNotFoundError) as e:
        print(f"warp-filament: error: {e}", file=sys.stderr)
        return 2
    print(f"-> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
