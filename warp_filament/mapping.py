"""Coexistence-zone mapping along Bu by adaptive refinement.

A map file is a scene file plus a ``[map]`` table:

    [map]
    bu = [0.5, 1e4]        # range (log-spaced start)
    start_points = 9       # coarse points
    runs_per_point = 200
    p_min = 0.05           # a class is present at a point when its fraction >= p_min
    tol_log10 = 0.05       # locate boundaries to this width in log10 Bu
    max_points = 60
    batch_runs = 20000

Each round evaluates the new points (a sweep of their Bu values, resumable, into DIR/round_NN) and
then bisects, in log Bu, every interval between neighbours whose sets of present classes differ,
until every such interval is narrower than tol_log10 (or max_points is reached).  A boundary of a
class is where it appears or disappears between two neighbours; it is reported as the geometric
midpoint of the final bracket, +- half its width in log10 Bu.  Coexistence zones are the Bu ranges
where two or more classes are present.  Every evaluated point is kept in DIR/map.json.
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import validate
from .atomic import write_text
from .scene import SceneError

MAP_KEYS = {"bu", "start_points", "runs_per_point", "p_min", "tol_log10", "max_points", "batch_runs"}


@dataclass
class MapSpec:
    scene: dict                 # the scene tables of the file
    bu_lo: float
    bu_hi: float
    start_points: int = 9
    runs_per_point: int = 200
    p_min: float = 0.05
    tol_log10: float = 0.05
    max_points: int = 60
    batch_runs: int = 20000


def load_map(path, overrides=()) -> MapSpec:
    """Read and check a map file (``validate.read_toml``, ``map_from_dict``); overrides:
    ``key=value`` items set before the check (``overrides.apply``)."""
    from .overrides import apply

    return map_from_dict(apply(validate.read_toml(path, "map"), overrides))


def map_from_dict(d: dict) -> MapSpec:
    """Check a map definition: the [map] keys (bu = [lo, hi] numbers with 0 < lo < hi, p_min in
    (0, 0.5), tol_log10 > 0, integers start_points >= 2, runs_per_point, max_points, batch_runs >= 1;
    whole floats accepted), and the scene tables as the sweep of one round would use them
    (``sweep.sweep_from_dict`` over bu = [lo, hi]: every field, the sizes).  Unknown keys are errors."""
    from .sweep import sweep_from_dict

    d = dict(d)
    m = d.pop("map", None)
    if not isinstance(m, dict):
        raise SceneError("a map file needs a [map] table")
    for k in m:
        if k not in MAP_KEYS:
            raise SceneError(f"unknown key map.{k}; allowed: {', '.join(sorted(MAP_KEYS))}")
    if "sweep" in d:
        raise SceneError("a map file takes no [sweep] table (each round is a sweep over bu)")
    bu = m.get("bu")
    if not (isinstance(bu, list) and len(bu) == 2):
        raise SceneError(f"map.bu must be [lo, hi] with 0 < lo < hi, got {bu!r}")
    lo = validate.number("map.bu[0]", bu[0], lo=0.0, lo_open=True)
    hi = validate.number("map.bu[1]", bu[1], lo=0.0, lo_open=True)
    if not lo < hi:
        raise SceneError(f"map.bu must be [lo, hi] with 0 < lo < hi, got {bu!r}")
    kw = {}
    if "p_min" in m:
        kw["p_min"] = validate.number("map.p_min", m["p_min"], lo=0.0, lo_open=True, hi=0.5, hi_open=True)
    if "tol_log10" in m:
        kw["tol_log10"] = validate.number("map.tol_log10", m["tol_log10"], lo=0.0, lo_open=True)
    for k in ("start_points", "runs_per_point", "max_points", "batch_runs"):
        if k in m:
            kw[k] = validate.integer(f"map.{k}", m[k], lo=2 if k == "start_points" else 1,
                                     hi=validate.MAX_AXIS if k in ("start_points", "max_points") else validate.MAX_INDEX)
    spec = MapSpec(scene=d, bu_lo=lo, bu_hi=hi, **kw)
    probe = json.loads(json.dumps(d))
    probe["sweep"] = {"runs_per_point": spec.runs_per_point, "batch_runs": spec.batch_runs,
                      "axes": {"bu": [lo, hi]}}
    if sweep_from_dict(probe).scene.dimension == 3:
        raise SceneError("filament.dimension = 3: maps of 3D scenes are not available (their classes are the "
                         "3D ones, the map refines the planar flip/loop/knot boundaries); use a sweep")
    rounds = max(spec.start_points, spec.max_points)
    validate.check_memory(rounds * spec.runs_per_point, _n_segments(d), _times(d), 0,
                          runs_key=f"map.runs_per_point ({rounds} points x {spec.runs_per_point} runs)")
    return spec


def _n_segments(d):
    return int(d.get("filament", {}).get("n_segments", 30))


def _times(d):
    return int(d.get("output", {}).get("times", 11))


def preflight_map(spec: MapSpec, out_dir, *, device=None) -> dict:
    """Before a map computes: ``out_dir`` is (or can be made) a writable folder with room for
    max_points x runs_per_point runs (batch files and merged stores of the rounds), and one round's
    sweep passes ``sweep.preflight_sweep``.  Writes nothing.  Returns the estimates."""
    from .engine import pick_device

    validate.output_dir(out_dir)
    pick_device(device)
    _map_json_replaceable(out_dir)
    runs = max(spec.start_points, spec.max_points) * spec.runs_per_point
    need = validate.sweep_bytes(runs, _n_segments(spec.scene), _times(spec.scene))
    validate.check_disk(out_dir, need)
    from . import batches                      # round 0 is known now: refuse what its sweep would refuse
    start = list(np.geomspace(spec.bu_lo, spec.bu_hi, spec.start_points))[: spec.max_points]
    batches.foreign(Path(out_dir) / "round_00", round_sweep(spec, start))
    return {"runs": runs, "disk_bytes": need}


def _map_json_replaceable(out_dir) -> None:
    """Refuse a DIR/map.json that is not a regular JSON file (a device, a FIFO, another file)."""
    import os

    if os.path.lexists(Path(out_dir) / "map.json"):
        validate.replaceable(Path(out_dir) / "map.json", "json")


def round_sweep(spec: MapSpec, bus):
    """The sweep of one round: the map's scene over the Bu values ``bus``."""
    from .sweep import sweep_from_dict

    d = json.loads(json.dumps(spec.scene))
    d["sweep"] = {"runs_per_point": spec.runs_per_point, "batch_runs": spec.batch_runs,
                  "axes": {"bu": [float(b) for b in bus]}}
    return sweep_from_dict(d)


def present(fractions: np.ndarray, p_min: float) -> frozenset:
    """Classes (codes) whose fraction is at least p_min; 'unsettled' (code 3) is not a shape."""
    return frozenset(int(c) for c in np.flatnonzero(fractions[:3] >= p_min))


def refine(points: dict, p_min: float, tol_log10: float) -> list[float]:
    """New Bu values: geometric midpoints of neighbour intervals whose present-class sets differ
    and that are wider than tol_log10.  points: {bu: fractions (4,)}."""
    bus = sorted(points)
    new = []
    for lo, hi in zip(bus[:-1], bus[1:]):
        if present(points[lo], p_min) != present(points[hi], p_min) and math.log10(hi / lo) > tol_log10:
            new.append(math.sqrt(lo * hi))
    return new


def boundaries(points: dict, p_min: float) -> list[dict]:
    """Where each class appears or disappears along Bu: bracket, midpoint and half width (log10)."""
    bus = sorted(points)
    out = []
    for lo, hi in zip(bus[:-1], bus[1:]):
        a, b = present(points[lo], p_min), present(points[hi], p_min)
        for c in sorted(a ^ b):
            out.append({"class": c, "event": "appears" if c in b else "disappears", "bu_lo": lo, "bu_hi": hi,
                        "bu": math.sqrt(lo * hi), "half_width_log10": 0.5 * math.log10(hi / lo)})
    return out


def coexistence(points: dict, p_min: float) -> list[list[float]]:
    """Bu ranges [first, last] of consecutive points where two or more classes are present."""
    zones, cur = [], None
    for bu in sorted(points):
        if len(present(points[bu], p_min)) >= 2:
            cur = [bu, bu] if cur is None else [cur[0], bu]
        elif cur is not None:
            zones.append(cur)
            cur = None
    if cur is not None:
        zones.append(cur)
    return zones


def run_map(spec: MapSpec, out_dir, *, device=None, evaluate=None, stream=None, sweep_runner=None) -> dict:
    """Adaptive refinement; ``evaluate(bus) -> {bu: fractions (4,)}`` defaults to engine sweeps, run by
    ``sweep_runner(sweep, out_dir, stream) -> store path`` (default: ``sweep.run_sweep`` on ``device``;
    the CLI passes ``cluster.run_sweep_distributed`` for --workers / --scheduler).
    out_dir is checked first (``validate.output_dir``: a writable folder, or one that can be made);
    each round's sweep is checked by ``sweep.run_sweep``."""
    stream = sys.stderr if stream is None else stream
    out = Path(out_dir)
    validate.output_dir(out)
    _map_json_replaceable(out)
    out.mkdir(parents=True, exist_ok=True)
    if evaluate is None:
        evaluate = _sweep_evaluator(spec, out, device, stream, sweep_runner)
    points: dict = {}
    todo = list(np.geomspace(spec.bu_lo, spec.bu_hi, spec.start_points))
    rnd = 0
    while todo and len(points) < spec.max_points:
        todo = todo[: spec.max_points - len(points)]
        points.update(evaluate(todo, rnd))
        rnd += 1
        todo = refine(points, spec.p_min, spec.tol_log10)
        stream.write(f"  map round {rnd}: {len(points)} points, {len(todo)} intervals to refine\n")
    result = {"points": {f"{bu:.10g}": [float(x) for x in fr] for bu, fr in sorted(points.items())},
              "flagged": int(sum(getattr(evaluate, "flagged", {}).values())),
              "boundaries": boundaries(points, spec.p_min), "coexistence": coexistence(points, spec.p_min),
              "p_min": spec.p_min, "tol_log10": spec.tol_log10, "runs_per_point": spec.runs_per_point,
              "converged": not todo, "classes": {"0": "flip", "1": "loop", "2": "knot", "3": "unsettled"}}
    write_text(out / "map.json", json.dumps(result, indent=1))       # temporary name, fsync, rename
    return result


def _sweep_evaluator(spec: MapSpec, out: Path, device, stream, sweep_runner=None):
    import h5py

    from .stats import class_frequencies
    from .sweep import run_sweep

    def evaluate(bus, rnd):
        """Fractions of the 4 classes per Bu of round ``rnd``; counts the round's flagged runs
        (non-zero /status) in ``evaluate.flagged[rnd]``."""
        sw, where = round_sweep(spec, bus), out / f"round_{rnd:02d}"
        path = (sweep_runner(sw, where, stream) if sweep_runner is not None
                else run_sweep(sw, where, device=device, stream=stream))
        with h5py.File(path, "r") as f:
            pts, cls = f["points"][:, 0], f["class"][()]
            evaluate.flagged[rnd] = int(np.count_nonzero(f["status"][()]))
        fr = class_frequencies(cls, n_classes=4).fractions
        return {float(b): fr[i] for i, b in enumerate(pts)}

    evaluate.flagged = {}
    return evaluate
