"""Command line: ``warp-filament run SCENE.toml --out FILE.h5 [--device cpu|cuda] [--set KEY=VALUE ...]``;
also ``sweep``, ``map``, ``rerun``, ``summary STORE [--format table|csv|json]``, ``plot KIND STORE``
(``plot movie STORE --run I``) and ``bench``.  Quiet (no Warp banner or module lines); ``-v`` shows
them.

Exit status: 0 done; 1 ``rerun``: the new store differs from the old one (the differing datasets are
named); 2 bad input (one line on stderr naming the field or path; nothing written); 3 ``run``,
``sweep`` or ``map``: some runs were flagged (non-zero /status; the stores are written;
``--allow-flagged`` gives 0); 74 the environment failed (full disk, permission lost while writing;
the input is fine: run the same command again); 130 interrupted (Ctrl-C), 143 SIGTERM, 129 SIGHUP
(one line; a sweep or map resumes with the same command).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

EXIT_OK, EXIT_DIFFERS, EXIT_INPUT, EXIT_FLAGGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_ENVIRONMENT, EXIT_TERMINATED, EXIT_HANGUP = 74, 143, 129


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2)."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(EXIT_INPUT)


def _fail(err) -> int:
    """Print one line naming the field or path; exit status 2 (bad input), or 74 when the
    environment failed (full disk, permission lost while writing: ``failures``)."""
    from . import failures

    if failures.environment_errno(err) is not None:
        print(f"warp-filament: error: {failures.message(err)}", file=sys.stderr)
        return failures.EXIT_ENVIRONMENT
    msg = " ".join(str(err).split()) or type(err).__name__
    print(f"warp-filament: error: {msg}", file=sys.stderr)
    return EXIT_INPUT


def _input_errors():
    from .scene import SceneError

    return (SceneError, ValueError, OSError, KeyError)


def main(argv=None) -> int:
    """Entry point; Ctrl-C, SIGTERM and SIGHUP stop with one line, this process's temporary files
    removed, and exit status 130, 143 or 129 (``signals``)."""
    from . import atomic, signals

    try:
        with signals.handled():
            return _main(argv)
    except KeyboardInterrupt as e:
        atomic.remove_live()
        print(signals.message(e), file=sys.stderr)
        return signals.exit_status(e)


def _main(argv=None) -> int:
    p = _Parser(prog="warp-filament", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="integrate a scene's ensemble and write an HDF5 store")
    r.add_argument("scene", help="scene TOML file")
    r.add_argument("--out", required=True, help="HDF5 file to write")
    r.add_argument("--device", default=None, help="cpu or cuda (default: cuda if present, else cpu)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    r.add_argument("--allow-flagged", action="store_true", help="exit 0 even when runs were flagged (else 3)")
    r.add_argument("--check", action="store_true", help="validate and preflight only: compute and write nothing")
    _set_option(r)
    w = sub.add_parser("sweep", help="run (or resume) a sweep into a folder of batch files + sweep.h5")
    w.add_argument("sweep", help="sweep TOML file (a scene plus a [sweep] table)")
    w.add_argument("--out", required=True, help="output folder (resumes what it already holds)")
    w.add_argument("--device", default=None, help="cpu or cuda (default: cuda if present, else cpu)")
    _cluster_options(w)
    w.add_argument("--check", action="store_true", help="validate and preflight only: compute and write nothing")
    w.add_argument("--allow-flagged", action="store_true", help="exit 0 even when runs were flagged (else 3)")
    _set_option(w)
    mp = sub.add_parser("map", help="locate coexistence zones along Bu by adaptive refinement")
    mp.add_argument("mapfile", help="TOML: a scene plus a [map] table")
    mp.add_argument("--out", required=True, help="output folder (map.json, one sweep per round)")
    mp.add_argument("--device", default=None)
    _cluster_options(mp)
    mp.add_argument("--check", action="store_true", help="validate and preflight only: compute and write nothing")
    mp.add_argument("--allow-flagged", action="store_true", help="exit 0 even when runs were flagged (else 3)")
    _set_option(mp)
    e = sub.add_parser("rerun", help="run again the scene recorded in a store, from its stored initial states")
    e.add_argument("store", help="HDF5 run store")
    e.add_argument("--out", required=True, help="HDF5 file to write")
    e.add_argument("--device", default=None, help="cpu or cuda (default: the store's device if present)")
    e.add_argument("--overwrite", action="store_true")
    g = sub.add_parser("plot", help="draw a figure from a run or sweep store")
    from .plots import ALL_KINDS
    g.add_argument("kind", choices=ALL_KINDS)
    g.add_argument("store", help="HDF5 store written by run or sweep (noisemap: the JSON of studies/noise_map.py)")
    g.add_argument("--out", required=True, help="PNG file to write (movie: .gif through Pillow, .mp4 through ffmpeg)")
    g.add_argument("--point", type=int, default=None,
                   help="sweep store: draw the runs of this point (shapes: default one row per point)")
    g.add_argument("--run", type=int, default=None, help="movie: the run to animate (default 0)")
    sm = sub.add_parser("summary", help="class counts and fractions (95 %% Wilson) per point of a store")
    sm.add_argument("store", help="run or sweep store (HDF5), a sweep folder, or a map folder")
    sm.add_argument("--format", default="table", choices=("table", "csv", "json"))
    u = sub.add_parser("units", help="buckling number Bu = eta_perp L^3 V_p / E_b from SI units (--table1: the paper's Table 1)")
    u.add_argument("--length", type=float, help="filament length L (m)")
    u.add_argument("--viscosity", type=float, help="perpendicular drag coefficient eta_perp (Pa s)")
    u.add_argument("--stiffness", type=float, help="bending stiffness E_b (N m^2)")
    u.add_argument("--speed", type=float, help="end speed V_p (m/s)")
    u.add_argument("--table1", action="store_true", help="recompute the paper's Table 1 from its inputs")
    el = sub.add_parser("elastica", help="Fig. 2: the exact static clamped elastica f_0x(d) against engine runs at low Bu (CPU)")
    el.add_argument("--out", required=True, help="PNG file to write (Fig. 2)")
    el.add_argument("--table", default=None, help="also write the error table vs Bu, N and C to this JSON file")
    el.add_argument("--device", default="cpu", help="device of the engine runs (default cpu)")
    sub.add_parser("bench", help="throughput benchmark (filament-steps/s); bench --help for options",
                   add_help=False)
    p.add_argument("-v", "--verbose", action="store_true",
                   help="show Warp's banner, module load lines and warnings (anywhere on the line)")
    argv = sys.argv[1:] if argv is None else list(argv)
    from . import provenance, quiet
    provenance.set_command(["warp-filament", *argv])
    verbose = any(a in ("-v", "--verbose") for a in argv)
    argv = [a for a in argv if a not in ("-v", "--verbose")]
    quiet.init(verbose)
    if argv[:1] == ["bench"]:
        from .benchmark import main as bench_main
        from .guards import check_bench
        try:
            check_bench(argv[1:])
            return bench_main(argv[1:])
        except _input_errors() as e:
            return _fail(e)
    args = p.parse_args(argv)
    provenance.set_command(["warp-filament", *argv], getattr(args, "overrides", ()))
    if args.cmd == "sweep":
        return _sweep(args)
    if args.cmd == "map":
        from .mapping import load_map, preflight_map, run_map
        try:
            spec = load_map(args.mapfile, args.overrides)
            est = preflight_map(spec, args.out, device=args.device)
            if args.check:
                print(f"ok: map of at most {spec.max_points} points x {spec.runs_per_point} runs, "
                      f"~{est['disk_bytes'] / 1e6:.3g} MB on disk at most -> {args.out}")
                return EXIT_OK
            if args.workers is not None or args.scheduler is not None:
                from .cluster import dask_client, run_sweep_distributed
                with dask_client(args.workers, args.scheduler, args.device) as client:
                    res = run_map(spec, args.out, device=args.device,
                                  sweep_runner=lambda sw, out, stream: run_sweep_distributed(
                                      sw, out, client, device=args.device, stream=stream))
            else:
                res = run_map(spec, args.out, device=args.device)
        except _input_errors() as err:
            return _fail(err)
        names = res["classes"]
        for b in res["boundaries"]:
            print(f"{names[str(b['class'])]} {b['event']} at Bu = {b['bu']:.4g} "
                  f"(bracket {b['bu_lo']:.4g} - {b['bu_hi']:.4g}, +- {b['half_width_log10']:.3f} in log10 Bu)")
        for z in res["coexistence"]:
            print(f"coexistence observed from Bu = {z[0]:.4g} to {z[1]:.4g}")
        bad = res["flagged"]
        _print_summary(args.out)
        print(f"-> {args.out}/map.json" + ("" if res["converged"] else "  (max_points reached: not converged)")
              + (f"  ({bad} runs flagged: see /status of the round stores; their class is unsettled)" if bad else ""))
        return EXIT_FLAGGED if bad and not args.allow_flagged else EXIT_OK
    if args.cmd == "rerun":
        return _rerun(args)
    if args.cmd == "summary":
        return _summary(args)
    if args.cmd == "units":
        return _units(args)
    if args.cmd == "elastica":
        return _elastica(args)
    if args.cmd == "plot":
        from .plots import JSON_KINDS, plot
        from .validate import input_file, input_store, output_file
        try:
            if args.kind in JSON_KINDS:
                input_file(args.store, f"plot {args.kind}: map file")
            else:
                input_store(args.store, "store")
            output_file(args.out, overwrite=True, kind="png")
            plot(args.kind, args.store, args.out, point=args.point, run=args.run)
        except _input_errors() as e:
            from .guards import name_the_path
            return _fail(name_the_path(e, args.kind, args.store))
        print(f"-> {args.out}")
        return 0

    from .scene import initial_states, load_scene
    from .validate import preflight_run

    try:
        scene = load_scene(args.scene, args.overrides)
        from .api import run_to_store

        if args.check:
            est = preflight_run(scene, args.out, overwrite=args.overwrite, device=args.device)
            if scene.initial_file is not None:          # the noise is valid by construction
                initial_states(scene)
            print(f"ok: {scene.runs} runs x {_steps_text(scene)}, {est['records']} records, "
                  f"~{est['store_bytes'] / 1e6:.3g} MB -> {args.out}")
            return EXIT_OK
        result, path = run_to_store(scene, args.out, device=args.device, overwrite=args.overwrite,
                                    progress=True)
    except _input_errors() as e:
        return _fail(e)
    bad = int(np.count_nonzero(result.status))
    _print_summary(path)
    print(f"{scene.runs} runs x {_steps_text(scene, result.info['steps_total'])} on {result.device} in {result.wall_s:.2f} s "
          f"-> {path}" + (f"  ({bad} runs flagged: see /status_message)" if bad else ""))
    return EXIT_FLAGGED if bad and not args.allow_flagged else EXIT_OK


def _steps_text(scene, total: int | None = None) -> str:
    """"T steps (U uniform, the geometric start G)": what a run integrates; total None: from the
    scene's grid (its first step from the noise; "U uniform steps + the geometric start" where the
    first step comes from the initial states)."""
    from .api import first_step
    from .classify import SETTLE_TAU
    from .grid import run_grid
    from .schemes import SCHEMES

    uniform = scene.n_steps
    m = SCHEMES[scene.scheme].growth_m if scene.growth_m is None else scene.growth_m
    if total is None:
        fs = first_step(scene)
        if fs is None:
            return f"{uniform} uniform steps + the geometric start"
        total = len(run_grid(uniform, fs, m, scene.output_times)) - 1
    split = abs(SETTLE_TAU * uniform - round(SETTLE_TAU * uniform)) > 1e-9     # the settle time splits a step
    return (f"{total} steps (integrator.uniform_steps = {uniform}, of which the first {m + 1} "
            f"are taken as a geometric start of {total - uniform + m + 1 - split} steps"
            + (f", and one split at the settle time tau = {SETTLE_TAU}" if split else "") + ")")


def _set_option(parser) -> None:
    """--set KEY=VALUE (repeatable): override a key of the file, validated as the file (overrides.py)."""
    parser.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE",
                        help="override a key of the file (drive.bu=300, sweep.runs_per_point=16; a TOML "
                             "value); repeatable, checked as the file is, recorded in the store")


def _summary(args) -> int:
    """``summary STORE``: the class table of a run or sweep store, a sweep folder or a map folder."""
    from .summary import format_summary, summarise
    from .validate import input_store

    try:
        from pathlib import Path
        if not Path(args.store).is_dir():
            input_store(args.store, "summary: store")
        print(format_summary(summarise(args.store), args.format))
    except _input_errors() as e:
        return _fail(e)
    return EXIT_OK


def _print_summary(path) -> None:
    """The class table of a store or map folder just written, on stdout (``summary.summarise``)."""
    from .summary import format_summary, summarise

    print(format_summary(summarise(path)))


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


def _units(args) -> int:
    """``warp-filament units``: print Bu, tau and the force unit, or Table 1 recomputed."""
    from .units import describe, table1_rows

    if args.table1:
        for r in table1_rows():
            print(f"{r['name']}: Bu = {r['eta_perp']:.3g} * ({r['length']:.3g})^3 * {r['speed']:.3g} / "
                  f"{r['stiffness']:.3g} = {r['bu']:.4g} (printed {r['bu_printed']:.4g}; "
                  f"the printed value needs L = {r['length_for_printed'] * 1e6:.3g} um)")
        return EXIT_OK
    missing = [n for n in ("length", "viscosity", "stiffness", "speed") if getattr(args, n) is None]
    if missing:
        return _fail(f"units: give --{', --'.join(missing)} (SI units), or --table1")
    try:
        print(describe(args.length, args.viscosity, args.stiffness, args.speed))
    except ValueError as e:
        return _fail(e)
    return EXIT_OK


def _elastica(args) -> int:
    """``warp-filament elastica``: draw Fig. 2 and (--table) write the error table with its landmarks."""
    import json

    from . import elastica

    try:
        from .validate import output_file
        output_file(args.out, overwrite=True)
        if args.table:
            output_file(args.table, overwrite=True)
        elastica.fig2(args.out, device=args.device)
        print(f"-> {args.out}")
        if args.table:
            rows = elastica.error_table(device=args.device)
            static = {"clamped": elastica.static_landmarks()}
            static.update({f"C={c:g}": elastica.static_landmarks(c) for c in sorted({r["clamp"] for r in rows})})
            with open(args.table, "w") as f:
                json.dump(dict(static=static, rows=rows), f, indent=1)
            for name, lm in static.items():
                print(f"exact, {name}: d1 {lm['d1']:.4f}  d2 {lm['d2']:.4f}  f_max {lm['f_max']:.3f}")
            print("errors against the exact curve with the same C | against the exact clamp; windows of d:",
                  ", ".join(f"{a:g}-{b:g}" for a, b in rows[0]["windows"]))
            print("    Bu    N      C |        same C       |     exact clamp     |   d1     d2    f_max")
            for r in rows:
                print(f"{r['bu']:6g} {r['n']:4d} {r['clamp']:6g} | " + " ".join(f"{e:6.3f}" for e in r["errors"])
                      + " | " + " ".join(f"{e:6.3f}" for e in r["errors_clamped"])
                      + f" | {r['d1']:.4f} {r['d2']:.4f} {r['f_max']:.3f}")
            print(f"-> {args.table}")
    except _input_errors() as e:
        return _fail(e)
    return EXIT_OK


def _rerun(args) -> int:
    """Reproduce a store: same scene, same initial states (kept in /initial_q), same grid; compare
    every dataset of both stores and name those that differ (exit 1).  ``rerun.rerun``: the input is
    read once and may not be the output."""
    from .rerun import rerun

    try:
        path, differ = rerun(args.store, args.out, device=args.device, overwrite=args.overwrite)
    except _input_errors() as e:
        return _fail(e)
    if differ:
        print(f"-> {path}  (differs from {args.store} in {', '.join(differ)})")
        return EXIT_DIFFERS
    print(f"-> {path}  (identical to {args.store}: every dataset)")
    return EXIT_OK


def _sweep(args) -> int:
    from .sweep import load_sweep, preflight_sweep, run_sweep

    try:
        sw = load_sweep(args.sweep, args.overrides)
        est = preflight_sweep(sw, args.out, device=args.device)
        print(f"sweep: {len(sw.points)} points x {sw.runs_per_point} runs, batches of {sw.batch_runs}",
              file=sys.stderr)
        if args.check:
            print(f"ok: {est['runs']} runs, ~{est['disk_bytes'] / 1e6:.3g} MB on disk -> {args.out}")
            return EXIT_OK
        if args.workers is not None or args.scheduler is not None:
            from .cluster import dask_client, run_sweep_distributed
            with dask_client(args.workers, args.scheduler, args.device) as client:
                path = run_sweep_distributed(sw, args.out, client, device=args.device)
        else:
            path = run_sweep(sw, args.out, device=args.device)
    except _input_errors() as e:
        return _fail(e)
    import h5py

    with h5py.File(path, "r") as h:
        bad = int(np.count_nonzero(h["status"][()]))
    _print_summary(path)
    print(f"-> {path}" + (f"  ({bad} runs flagged: see /status; their class is unsettled)" if bad else ""))
    return EXIT_FLAGGED if bad and not args.allow_flagged else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
