"""Property tests of the input contract (issue 15): generated scene, sweep and map files and Python
arguments either give one line naming a field or path, exit status 2 and nothing written, or are
accepted (``--check``: validated and preflighted, nothing written; a few are run for real and must
give a valid store).  Never a traceback, never another status.

The number of examples per test is WARP_FILAMENT_CONTRACT_EXAMPLES (default 60); with
WARP_FILAMENT_CONTRACT_REPORT=FILE the counts of cases tried, refused and accepted are written to
FILE as JSON (docs/stability.md, "Bad input and faults")."""
import contextlib
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from warp_filament import store, validate
from warp_filament.cli import EXIT_FLAGGED, EXIT_INPUT, main
from warp_filament.options import Kernel, Numerics, Physics, RunParams, SaveAt
from warp_filament.scene import TOML_KEYS, Scene, SceneError

EXAMPLES = int(os.environ.get("WARP_FILAMENT_CONTRACT_EXAMPLES", "60"))
COUNTS: dict = {}
NAMES = tuple(f"{t}." for t in TOML_KEYS) + tuple(f"[{t}]" for t in TOML_KEYS) + \
    ("sweep.", "map.", "[sweep]", "[map]", "--out", "--device", "ensemble.runs", "integrator.", "simulate:",
     "flow", "contact", "states")
SETTINGS = dict(deadline=None, suppress_health_check=list(HealthCheck), database=None)


def count(test, outcome):
    c = COUNTS.setdefault(test, {"tried": 0, "refused": 0, "accepted": 0, "violations": 0})
    c["tried"] += 1
    c[outcome] += 1


# ------------------------------------------------------------------ TOML writing

def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml(d):
    lines = []
    for table, content in d.items():
        if not isinstance(content, dict):
            lines.append(f"{table} = {toml_value(content)}")
    for table, content in d.items():
        if isinstance(content, dict):
            sub = {k: v for k, v in content.items() if not (isinstance(v, dict) and k == "axes")}
            lines.append(f"[{table}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in sub.items()]
            if "axes" in content and isinstance(content["axes"], dict):
                lines.append(f"[{table}.axes]")
                lines += [f"{k} = {toml_value(v)}" for k, v in content["axes"].items()]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ strategies

junk = st.one_of(st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                 st.text(max_size=6), st.lists(st.one_of(st.integers(-5, 5), st.floats(-10, 10)), max_size=3),
                 st.just([[1.0, 2.0]]), st.just(1e9), st.just(-0.0))
PLAUSIBLE = {
    "n_segments": st.one_of(st.integers(2, 12), st.just(6.0), st.just(6.5), st.just("6"), st.just(10**9)),
    "gamma": st.floats(-1.0, 200.0), "bu": st.one_of(st.floats(-1.0, 1e5), st.just(0.0)),
    "a": st.floats(-0.5, 1.5), "t_final": st.floats(0.0, 0.2), "runs": st.one_of(st.integers(0, 8), st.just(8.0),
                                                                                  st.just(1e9), st.just(2.5)),
    "steps": st.one_of(st.sampled_from([40, 200, 201, 2000, 1e9, 2e3, 200.5]), st.integers(-3, 300)),
    "times": st.one_of(st.integers(0, 12), st.just(5.0), st.just(11.0)), "seed": st.one_of(st.integers(-2, 9),
                                                                                           st.just(2.0)),
    "scheme": st.sampled_from(["bdf1", "bdf2", "bdf3", "rk4", ""]),
    "solver": st.sampled_from(["chain", "dense", "qr"]), "precision": st.sampled_from(["float64", "float32", 64]),
    "c": st.floats(-1.0, 1e4), "kt": st.floats(-1e-3, 1e-2), "protocol": st.sampled_from(["constant", "ramp", "x"]),
    "protocol_time": st.floats(-0.5, 1.5), "growth_m": st.one_of(st.integers(-1, 300), st.just(8.0)),
    "noise_variance": st.floats(-1e-14, 1e-10), "forces": st.one_of(st.booleans(), st.just(1)),
    "log_times": st.integers(-2, 5), "max_newton": st.integers(-1, 30), "ends": st.sampled_from(["driven", "free"]),
    "shear": st.floats(-2, 2), "extension": st.floats(-2, 2), "range": st.floats(0, 0.3),
    "strength": st.floats(-1, 2), "first_step": st.floats(0, 1e-2), "file": st.sampled_from(["", "q0.npy", "missing.npy"]),
}


@st.composite
def scene_dict(draw, max_bad=3):
    """A scene table set: a small valid base (N = 6, 200 steps) with up to ``max_bad`` fields replaced
    by plausible or junk values, sometimes an unknown key or table."""
    d = {"filament": {"n_segments": 6}, "drive": {"bu": 50.0},
         "integrator": {"uniform_steps": 200, "growth_m": 8}, "output": {"times": 5}, "ensemble": {"runs": 2}}
    fields = [(t, k) for t, keys in TOML_KEYS.items() for k in keys]
    if max_bad < 3 and draw(st.integers(0, 2)) > 0:
        return d
    for t, k in draw(st.lists(st.sampled_from(fields), max_size=max_bad)):
        value = draw(st.one_of(PLAUSIBLE.get(k, junk), junk) if draw(st.booleans()) else PLAUSIBLE.get(k, junk))
        d.setdefault(t, {})[k] = value
    extra = draw(st.sampled_from([None, None, None, "key", "table", "drop_bu", "scalar_table"]))
    if extra == "key":
        d["drive"]["speed"] = 1.0
    elif extra == "table":
        d["solver"] = {"x": 1}
    elif extra == "drop_bu":
        d["drive"].pop("bu", None)
    elif extra == "scalar_table":
        d["filament"] = 3
    return d


def axis_spec():
    num = st.one_of(st.floats(-1.0, 200.0), st.integers(-2, 100))
    good = st.one_of(st.lists(st.floats(20.0, 100.0), min_size=1, max_size=3),
                     st.tuples(st.floats(20.0, 40.0), st.floats(40.0, 100.0), st.integers(1, 4)).map(
                         lambda x: {"log": list(x)}))
    bad = st.one_of(st.lists(num, min_size=0, max_size=4),
                     st.fixed_dictionaries({"log": st.lists(st.one_of(num, st.just("3"), st.just(1e9), st.just(2.5)),
                                                            min_size=2, max_size=4)}),
                     st.fixed_dictionaries({"lin": st.tuples(num, num, st.one_of(st.integers(-1, 6), st.just(4.0),
                                                                                  st.just(1e9))).map(list)}),
                     st.just([[1.0, 2.0]]), st.just("1.0"), st.just({"geo": [1, 2, 3]}), junk)
    return st.one_of(good, good, bad)


def good_axis():
    return st.one_of(st.lists(st.floats(20.0, 100.0), min_size=1, max_size=3),
                     st.tuples(st.floats(20.0, 40.0), st.floats(40.0, 100.0), st.integers(1, 4)).map(
                         lambda x: {"log": list(x)}),
                     st.tuples(st.floats(0.0, 0.5), st.floats(0.5, 1.0), st.just(2.0)).map(lambda x: {"lin": list(x)}))


@st.composite
def sweep_dict(draw):
    """A valid small sweep, then one part made bad (or none): the scene tables, an axis, the [sweep]
    keys, an unknown key."""
    mode = draw(st.sampled_from(["clean", "clean", "scene", "axes", "keys", "extra"]))
    d = draw(scene_dict(max_bad=1)) if mode == "scene" else draw(scene_dict(max_bad=0))
    if draw(st.booleans()):
        d.pop("ensemble", None)
    axes = {"bu": draw(good_axis())}
    if draw(st.booleans()):
        axes[draw(st.sampled_from(["a", "gamma", "c"]))] = draw(st.lists(st.floats(0.1, 1.0), min_size=1, max_size=2))
    if mode == "axes":
        axes[draw(st.sampled_from(["bu", "a", "c", "gamma", "t_final", "n"]))] = draw(axis_spec())
        if draw(st.integers(0, 5)) == 0:
            axes = {}
    sw = {"axes": axes}
    for k in ("runs_per_point", "batch_runs"):
        if draw(st.booleans()):
            sw[k] = draw(st.one_of(st.integers(1, 4), st.just(2.0)))
        if mode == "keys" and draw(st.booleans()):
            sw[k] = draw(st.one_of(st.integers(-1, 6), st.just(4.5), st.just(1e9), st.just("4"), st.just(True)))
    if mode == "extra":
        sw[draw(st.sampled_from(["extra", "runs", "axis"]))] = 1
    d["sweep"] = sw
    return d


@st.composite
def map_dict(draw):
    """A valid small map, then one part made bad (or none): the scene tables or the [map] keys."""
    mode = draw(st.sampled_from(["clean", "clean", "scene", "keys", "keys"]))
    d = draw(scene_dict(max_bad=1)) if mode == "scene" else draw(scene_dict(max_bad=0))
    num = st.one_of(st.floats(-1.0, 1e4), st.just("1"), st.just(0.0))
    m = {"bu": draw(st.sampled_from([[20.0, 100.0], [30.0, 60.0], [25, 400]])), "runs_per_point": 2}
    good = {"start_points": st.integers(2, 5), "runs_per_point": st.integers(1, 4), "p_min": st.floats(0.01, 0.49),
            "tol_log10": st.floats(0.01, 1.0), "max_points": st.integers(1, 60), "batch_runs": st.integers(1, 100)}
    bad = {"bu": st.one_of(st.lists(num, min_size=1, max_size=3), num, st.just([100.0, 20.0])),
           "start_points": st.one_of(st.integers(-1, 1), st.just(3.5), st.just(1e9)),
           "runs_per_point": st.one_of(st.integers(-1, 0), st.just(1e12), st.just("4")),
           "p_min": st.one_of(st.floats(-0.1, 0.0), st.floats(0.5, 0.7), st.just("0.1")),
           "tol_log10": st.one_of(st.floats(-0.1, 0.0), st.just([0.1])),
           "max_points": st.one_of(st.just(0), st.just(1e9)), "batch_runs": st.one_of(st.just(0), st.just(2.5)),
           "bogus": st.just(1)}
    for k, s in good.items():
        if draw(st.integers(0, 3)) == 0:
            m[k] = draw(s)
    if mode == "keys":
        k = draw(st.sampled_from(sorted(bad)))
        m[k] = draw(bad[k])
    d["map"] = m
    return d


# ------------------------------------------------------------------ the contract

def run_cli(args):
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as e:
            rc = e.code
    return rc, [ln for ln in err.getvalue().splitlines() if ln.strip()], out.getvalue()


def listing(folder):
    return sorted((str(p.relative_to(folder)), p.stat().st_size) for p in Path(folder).rglob("*"))


def assert_contract(test, cmd, d, *, extra_files=None, real=False, allowed=(0,), after=None):
    """Write d as TOML, run the CLI; refused -> one line naming a field or the path, status 2, nothing
    written; accepted -> status in ``allowed`` (with --check: nothing written)."""
    with tempfile.TemporaryDirectory(prefix="wf_contract_") as tmp:
        tmp = Path(tmp)
        f = tmp / "in.toml"
        f.write_text(toml(d))
        if extra_files:
            extra_files(tmp)
        before = listing(tmp)
        out = tmp / ("out.h5" if cmd == "run" else "out")
        args = [cmd, f, "--out", out, "--device", "cpu"] + ([] if real else ["--check"])
        rc, err, stdout = run_cli(args)
        if rc == EXIT_INPUT:
            assert len(err) == 1 and err[0].startswith("warp-filament: error: "), err
            msg = err[0]
            assert any(n in msg for n in NAMES) or str(tmp) in msg, msg
            assert "Traceback" not in msg
            assert listing(tmp) == before, (msg, listing(tmp), before)
            count(test, "refused")
            return None
        assert rc in allowed, (rc, err)
        if not real:
            assert listing(tmp) == before
        if after is not None:
            after(tmp, out, rc)
        count(test, "accepted")
        return rc


def npy_files(tmp):
    np.save(tmp / "q0.npy", np.cumsum(np.full((2, 8), 1e-7), axis=1))


@settings(max_examples=EXAMPLES * 2, **SETTINGS)
@given(d=scene_dict())
def test_scene_files(d):
    assert_contract("scene files (run --check)", "run", d, extra_files=npy_files)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(d=sweep_dict())
def test_sweep_files(d):
    assert_contract("sweep files (sweep --check)", "sweep", d)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(d=map_dict())
def test_map_files(d):
    assert_contract("map files (map --check)", "map", d)


@settings(max_examples=max(4, EXAMPLES // 10), **SETTINGS)
@given(bu=st.floats(20.0, 200.0), a=st.floats(0.0, 1.0), gamma=st.floats(0.1, 2.0), runs=st.integers(1, 3),
       times=st.sampled_from([2, 3, 5, 5.0]), seed=st.integers(0, 5), junk_key=st.integers(0, 3).map(lambda x: x == 0))
def test_accepted_scenes_make_valid_stores(bu, a, gamma, runs, times, seed, junk_key):
    """Run for real (one kernel variant, N = 6): a valid store or a one-line refusal."""
    d = {"filament": {"n_segments": 6, "gamma": gamma}, "drive": {"bu": bu, "a": a}, "ensemble": {"runs": runs},
         "initial": {"seed": seed}, "integrator": {"uniform_steps": 200, "growth_m": 8}, "output": {"times": times}}
    if junk_key:
        d["output"]["every"] = 2
    def valid_store(tmp, out, rc):
        assert store.verify(out) is None
        s = store.read(out)
        nt = int(times)
        assert s["q"].shape == (runs, nt, 8) and s["forces"].shape == (runs, nt, 4) and s["status"].shape == (runs,)
        assert set(np.unique(s["status"])) <= {0, 1, 2, 3, 4}
        assert (rc == EXIT_FLAGGED) == bool(np.any(s["status"] != 0))
        for i in np.flatnonzero(s["status"] == 0):
            assert np.all(np.isfinite(s["q"][i])) and np.all(np.isfinite(s["forces"][i]))
        assert not list(tmp.glob("*.partial"))

    rc = assert_contract("scenes run for real (run)", "run", d, real=True, allowed=(0, EXIT_FLAGGED),
                         after=valid_store)
    assert (rc is None) == junk_key


# ------------------------------------------------------------------ Python arguments

arrays = st.one_of(st.floats(-2.0, 200.0), st.integers(-1, 100), st.just(np.nan), st.just("1"),
                   st.lists(st.floats(-2.0, 200.0), min_size=0, max_size=4), st.just([[1.0], [2.0]]),
                   st.just(None), st.just(np.array([1.0, 2.0, 3.0]).astype(np.float32)))
BAD_ARGS = {
    "runs": st.just(0), "n": st.integers(0, 2), "x1_rows": st.integers(0, 5),
    "dtype": st.sampled_from([complex, object, bool]), "bu": arrays, "a": arrays, "clamp": arrays,
    "gamma": arrays, "t_final": arrays,
    "steps": st.one_of(st.integers(-1, 400), st.just(200.5), st.just(1e9), st.just("200")),
    "n_times": st.one_of(st.integers(0, 12), st.just(4.5)), "scheme": st.sampled_from(["x", "bdf1", 3]),
    "solver": st.sampled_from(["dense", None, "qr"]), "kt": st.floats(-1, 1),
    "contact": st.one_of(st.tuples(st.floats(-0.1, 0.3), st.floats(-1, 2)), st.just("x"), st.just((1.0,))),
    "flow": st.one_of(st.just([[0.0, 1.0], [0.0, 0.0]]), st.just([1.0, 2.0]), st.just([[np.inf, 0], [0, 0]])),
    "noise_seeds": st.one_of(st.lists(st.integers(0, 9), max_size=4), st.just([0.5, 1.0]), st.just("s")),
}


@st.composite
def simulate_case(draw):
    """Valid arguments of a small batch, then up to two of them replaced by bad or borderline values."""
    runs = draw(st.integers(1, 4))
    c = dict(runs=runs, n=draw(st.integers(3, 8)), x1_rows=runs,
             dtype=draw(st.sampled_from([np.float64, np.float32, np.int64])),
             bu=draw(st.one_of(st.floats(1.0, 50.0), st.lists(st.floats(1.0, 50.0), min_size=runs, max_size=runs))),
             a=draw(st.floats(0.0, 1.0)), clamp=draw(st.one_of(st.none(), st.floats(0.0, 10.0))),
             gamma=draw(st.floats(0.01, 100.0)), t_final=draw(st.floats(1e-4, 0.015)), steps=200,
             n_times=draw(st.sampled_from([2, 3, 5, 5.0, 11])), scheme="bdf3", solver="chain", kt=0.0,
             contact=None, flow=None, noise_seeds=None)
    for k in draw(st.lists(st.sampled_from(sorted(BAD_ARGS)), max_size=2, unique=True)):
        c[k] = draw(BAD_ARGS[k])
    return c


@settings(max_examples=EXAMPLES * 3, **SETTINGS)
@given(c=simulate_case())
def test_simulate_arguments(c):
    """validate.simulate_args (the first thing engine.simulate does): a one-line SceneError naming the
    argument, or converted arrays of the right shapes, finite and in range."""
    runs, n, dtype = c["runs"], c["n"], c["dtype"]
    theta0 = np.cumsum(np.full((runs, n), 1e-7), axis=1).astype(dtype) if dtype is not object else \
        np.full((runs, n), None)
    x1 = np.zeros((c["x1_rows"], 2))
    try:
        v = validate.simulate_args(theta0, x1, RunParams(c["bu"], c["a"], c["clamp"], c["gamma"], c["t_final"],
                                                         seeds=c["noise_seeds"]),
                                   Numerics(scheme=c["scheme"], steps=c["steps"], growth_m=8, solver=c["solver"]),
                                   Physics(flow=c["flow"], kt=c["kt"], contact=c["contact"]),
                                   SaveAt(times=c["n_times"]), Kernel(block_dim=256))
    except SceneError as e:
        msg = str(e)
        assert "\n" not in msg and any(k in msg for k in NAMES), msg
        count("simulate arguments (validate.simulate_args)", "refused")
        return
    count("simulate arguments (validate.simulate_args)", "accepted")
    assert v.theta0.shape == (runs, n) and v.theta0.dtype == np.float64 and runs >= 1 and n >= 3
    assert v.x1.shape == (runs, 2)
    p = v.per_run
    for k in ("bu", "a", "clamp", "gamma", "t_final"):
        assert p[k].shape == (runs,) and p[k].dtype == np.float64 and np.all(np.isfinite(p[k])), k
    assert np.all(p["bu"] > 0) and np.all((0 <= p["a"]) & (p["a"] <= 1)) and np.all(p["clamp"] >= 0)
    assert np.all((p["gamma"] > 0) & (p["gamma"] <= 100)) and np.all(p["t_final"] > 0)
    assert np.all(p["bu"] * p["t_final"] < 1.0)
    nm, ph, sv = v.numerics, v.physics, v.save
    assert type(nm.steps) is int and type(sv.times) is int and nm.steps % (sv.times - 1) == 0
    assert v.seeds.shape == (runs,) and v.seeds.dtype.kind == "i"
    if c["noise_seeds"] is not None:
        np.testing.assert_array_equal(v.seeds, np.asarray(c["noise_seeds"]) % (2**31 - 1))
    if ph.contact is not None:
        assert 0 < ph.contact[0] <= 1.0 / n and ph.contact[1] > 0 and nm.solver == "dense"
    if ph.kt > 0:
        assert nm.scheme == "bdf1" and nm.solver == "chain"


GOOD_FIELDS = {
    "n_segments": st.one_of(st.integers(3, 40), st.just(30.0)), "gamma": st.floats(0.01, 100.0),
    "a": st.floats(0.0, 1.0), "t_final": st.floats(1e-4, 0.009), "runs": st.one_of(st.integers(1, 100), st.just(8.0)),
    "seed": st.one_of(st.integers(0, 100), st.just(2.0)), "steps": st.sampled_from([2000, 2000.0, 4000, 200]),
    "output_times": st.sampled_from([2, 3, 5, 11, 11.0, 101]), "clamp": st.floats(0.0, 100.0),
    "scheme": st.sampled_from(["bdf1", "bdf2", "bdf3"]), "solver": st.sampled_from(["chain", "dense"]),
    "kt": st.none(), "noise_variance": st.floats(1e-16, 1e-10), "max_newton": st.integers(1, 100),
    "output_forces": st.booleans(), "growth_m": st.one_of(st.integers(1, 64), st.just(8.0)),
}


@st.composite
def scene_kwargs(draw):
    kw = {}
    for k in draw(st.lists(st.sampled_from(sorted(GOOD_FIELDS)), max_size=4, unique=True)):
        kw[k] = draw(GOOD_FIELDS[k] if draw(st.integers(0, 3)) else st.one_of(junk, st.integers(0, 300),
                                                                               st.floats(0, 2)))
    return kw


@settings(max_examples=EXAMPLES * 2, **SETTINGS)
@given(kw=scene_kwargs(), bu=st.one_of(st.floats(1.0, 100.0), st.floats(1.0, 100.0), st.floats(-1, 1e3), junk))
def test_scene_arguments(kw, bu):
    """Scene(**kw): SceneError naming a field, or a Scene whose integer fields are ints and that
    validates again unchanged."""
    try:
        s = Scene(bu=bu, **kw)
    except SceneError as e:
        msg = str(e)
        assert "\n" not in msg and any(n in msg for n in NAMES), msg
        count("Scene(**kwargs)", "refused")
        return
    count("Scene(**kwargs)", "accepted")
    for name in ("n_segments", "runs", "seed", "output_times", "max_newton"):
        assert type(getattr(s, name)) is int, name
    assert Scene(**s.to_dict()) == s


def test_zz_report():
    """Write the counts (cases tried, refused, accepted; violations are failures above, so 0 here)."""
    path = os.environ.get("WARP_FILAMENT_CONTRACT_REPORT")
    assert all(c["violations"] == 0 for c in COUNTS.values())
    if path:
        old = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        old.update(COUNTS)
        Path(path).write_text(json.dumps(old, indent=1))
