"""Hard cases of the engine, measured: do they hold (status 0, ends on the drive, energy balance)
or are they flagged cleanly (status != 0, NaN records after the failure, neighbours untouched)?

    python studies/stability.py [--device cpu|cuda] [--out docs/stability.md] [--quick] [--no-n200] [--newton-test T]

Writes a Markdown report to --out:

* one table row per hard case: settings, outcome (held / flagged with the status message and the
  record interval of the failure), max constraint error (``diagnostics.end_error``: both end
  positions against the prescribed drive, relative to the initial end positions, units of L),
  max energy-balance error (below), worst Newton count, engine wall time (kernels already loaded);
* a batch-isolation check: the N = 30 float64 cases of one grid in a single batch, held and
  flagged runs mixed, against each run alone on the same grid (bitwise);
* "Stability region": for bdf2 and bdf3, the smallest ``steps`` (largest step) that still
  finishes with status 0 and the ends on the drive to < 1e-10 L, vs Bu (N = 30) and vs N
  (Bu = 100), with the whole pass/fail pattern of the scan and the final-shape deviation from
  the finest step count of the scan.

Energy balance: dE/dt = P - D, E = ``diagnostics.elastic_energy`` (clamp included),
P = f_0x (1 - a) Bu - f_Nx (1 + a) Bu (contact power, the ends move along x only),
D = ``reference.dissipation`` >= 0 with the rates of ``reference.rates`` (the independent dense
assembly of model.md).  Reported: max over records j >= k0 of
|E(t_j) - E(t_k0) - cumtrapz(P - D)(t_k0 .. t_j)| / trapz(|P|)(t_k0 .. t_end), k0 = 5 % of the
records (skips the singular start); for a flagged run, over its records before the failure.  The
trapezoid on the records is second order, so the number is an upper bound that includes the
quadrature error: records are every grid point of the uniform part where affordable.

Every run takes the Newton test ``--newton-test`` (default update, the test docs/stability.md was
measured with; the engine's default is carried).  Feeds docs/stability.md (the whole page).
"""
from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field, replace

import numpy as np
import warp as wp

from warp_filament import Scene, options
from warp_filament.api import first_step as scene_first_step
from warp_filament.diagnostics import elastic_energy, end_error, nodes
from warp_filament.engine import STATUS_MESSAGES, simulate
from warp_filament.options import RunParams
from warp_filament.reference import dissipation, rates
from warp_filament.scene import SceneError, initial_states
from warp_filament.validate import NEWTON_TESTS

PAPER_VAR = 1e-14
CONSTRAINT_TOL = {"float64": 1e-10, "float32": 5e-6}   # units of L
ENERGY_TOL = 1e-2                                      # of trapz(|P|)


# ----------------------------------------------------------------------------------------------
# initial states

def noise_state(n, var=PAPER_VAR, seed=0, bu=100.0):
    """The engine's own noise start (Scene sampling, run 0 of ``seed``) and the scene's first step."""
    sc = Scene(bu=bu, n_segments=n, noise_variance=var, seed=seed)
    th, x1 = initial_states(sc)
    return th, x1, scene_first_step(sc)


def sine_state(n, k, eps):
    """theta_1 = 0, alpha_j = eps sin(k pi s_j) at the joints s_j = (j - 1) / N, j = 2..N."""
    s = np.arange(1, n) / n
    alpha = eps * np.sin(k * np.pi * s)
    return np.concatenate([[0.0], np.cumsum(alpha)])[None, :], np.zeros((1, 2))


def buckled_state(n=30, bu=10.0, frac=0.3, device="cpu"):
    """Final state of a paper-noise run at Bu = bu stopped at t = frac * 0.9 / Bu (and the run
    continued to 0.9 / Bu uninterrupted, for comparison)."""
    th, x1, fs = noise_state(n, bu=bu)
    t_full = 0.9 / bu
    fs_part = scene_first_step(Scene(bu=bu, n_segments=n, t_final=frac * t_full))
    part = simulate(th, x1, RunParams(bu, 0.0, 0.0, 0.5, frac * t_full),
                    **options.split(steps=2000, times=11, first_step=fs_part, newton_test=NEWTON_TEST), device=device)
    full = simulate(th, x1, RunParams(bu, 0.0, 0.0, 0.5, t_full),
                    **options.split(steps=2000, times=11, first_step=fs, newton_test=NEWTON_TEST), device=device)
    q = part.q[0, -1]
    return np.cumsum(q[2:])[None, :], q[None, :2].copy(), full


# ----------------------------------------------------------------------------------------------
# cases

@dataclass
class Case:
    name: str
    state: tuple                  # (theta0 (1, N), x1 (1, 2))
    bu: float
    a: float = 0.0
    clamp: float = 0.0
    gamma: float = 0.5
    t_final: float | None = None  # default 0.9 / Bu
    scheme: str = "bdf3"
    steps: int = 2000
    growth_m: int | None = None
    first_step: float | None = None     # None: the engine estimates it from the state
    first_step_label: str = "auto"
    n_times: int = 2001
    precision: str = "float64"
    clamp_on: bool | None = None
    max_evals: int = 2000               # reference-rate evaluations for the energy balance
    expect: str = "held"                # held | flagged | either (documentation only)
    note: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def n(self):
        return self.state[0].shape[1]

    @property
    def T(self):
        return 0.9 / self.bu if self.t_final is None else self.t_final

    def settings(self):
        parts = [f"N={self.n}", f"Bu={self.bu:g}"]
        if self.a:
            parts.append(f"a={self.a:g}")
        if self.clamp:
            parts.append(f"C={self.clamp:g}")
        if self.gamma != 0.5:
            parts.append(f"gamma={self.gamma:g}")
        parts.append("T=0.9/Bu" if self.t_final is None else
                     (f"T={self.t_final * self.bu:g}/Bu" if self.t_final * self.bu >= 0.01 else f"T={self.t_final:g}"))
        parts.append(f"{self.scheme} steps={self.steps}")
        if self.growth_m is not None:
            parts.append(f"m={self.growth_m}")
        parts.append(f"first_step={self.first_step_label}")
        parts.append(f"{self.n_times} rec")
        if self.precision != "float64":
            parts.append(self.precision)
        return ", ".join(parts)


def build_cases(device, with_n200=True, quick=False):
    cases = []
    th, x1, fs = noise_state(30)
    paper = (th, x1)
    api = dict(first_step=fs, first_step_label=f"api {fs:.1e}")

    for bu in ([1e-3, 1.0, 100.0, 1e5] if quick else [1e-3, 0.1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5]):
        cases.append(Case(f"paper noise, Bu={bu:g}", paper, bu, expect="either" if bu == 1e-3 else "held",
                          **api))
    cases.append(Case("paper noise, Bu=1e-3, 4x steps", paper, 1e-3, steps=8000, **api))
    cases.append(Case("paper noise, Bu=1, 4x steps", paper, 1.0, steps=8000, n_times=8001, max_evals=8001, **api))
    # larger N (slow): the reference rates are O(N^3) per state, fewer records
    th100, x100, fs100 = noise_state(100)
    cases.append(Case("N=100, Bu=1e3", (th100, x100), 1e3, n_times=401, max_evals=401,
                      first_step=fs100, first_step_label=f"api {fs100:.1e}"))
    if with_n200:
        th200, x200, fs200 = noise_state(200)
        cases.append(Case("N=200, Bu=1e3", (th200, x200), 1e3, n_times=201, max_evals=201,
                          first_step=fs200, first_step_label=f"api {fs200:.1e}"))
    # clamp, asymmetric drive, drag anisotropy
    for bu in (10.0, 1e3):
        cases.append(Case(f"clamp C=1e4, Bu={bu:g}", paper, bu, clamp=1e4, **api))
    for bu in (10.0, 1e3):
        cases.append(Case(f"a=1 (proximal end fixed), Bu={bu:g}", paper, bu, a=1.0, **api))
    for g in (0.1, 1.0, 2.0):
        cases.append(Case(f"gamma={g:g}, Bu=100", paper, 100.0, gamma=g, **api))
    # 10x longer than the paper is infeasible: at t = 1/Bu the end-to-end distance is -1 L (the
    # filament straight and reversed) and no inextensible filament can follow the drive further;
    # simulate() and Scene refuse Bu * t_final >= 1.  The longest feasible run: T = 0.99/Bu.
    for bu in ([1.0, 100.0] if quick else [1.0, 100.0, 1e4]):
        cases.append(Case(f"T=0.99/Bu (ends nearly reversed), Bu={bu:g}", paper, bu, t_final=0.99 / bu,
                          expect="either", note="end-to-end -0.98 L at t_final", **api))
    # too-large steps
    for steps, m, bu in [(20, 8, 1.0), (20, 8, 100.0), (20, 8, 1e4), (10, 4, 100.0), (4, 2, 100.0)]:
        cases.append(Case(f"steps={steps}, Bu={bu:g}", paper, bu, steps=steps, growth_m=m, n_times=steps + 1,
                          expect="either", note="records too few for the energy quadrature", **api))
    # float32
    for bu in ([100.0] if quick else [10.0, 100.0, 1e4]):
        cases.append(Case(f"float32, Bu={bu:g}", paper, bu, precision="float32", **api))
    # initial states
    th30, x30, fs30 = noise_state(30, var=1e-30)
    tiny = (th30, x30)
    cases.append(Case("noise var 1e-30, api first step", tiny, 100.0, first_step=fs30,
                      first_step_label=f"api {fs30:.1e}"))
    cases.append(Case("noise var 1e-30, first_step=None", tiny, 100.0))
    cases.append(Case("noise var 1e-30, paper's first step", tiny, 100.0, expect="either",
                      note="first step 1e16x the onset time", **api))
    cases.append(Case("noise var 1e-30, float32, api first step", tiny, 100.0, precision="float32",
                      first_step=fs30, first_step_label=f"api {fs30:.1e}", expect="either"))
    cases.append(Case("paper noise, float32, first step 4e-34", paper, 100.0, precision="float32",
                      first_step=fs30, first_step_label=f"{fs30:.1e}", expect="either",
                      note="the first step of the 1e-30 noise, as in a batch that mixes both"))
    straight = (np.zeros((1, 30)), np.zeros((1, 2)))
    cases.append(Case("exactly straight, first_step=None", straight, 100.0, expect="flagged"))
    cases.append(Case("exactly straight, api first step", straight, 100.0, expect="flagged", **api))
    for k, eps in ([(1, 1e-7), (3, 1e-7)] if quick else [(1, 1e-7), (2, 1e-7), (3, 1e-7), (1, 1e-3), (5, 1e-3)]):
        cases.append(Case(f"sine mode k={k}, eps={eps:g}", sine_state(30, k, eps), 100.0, expect="either"))
    cases.append(Case("sine mode k=1, eps=1e-7, first step 1e-18", sine_state(30, 1, 1e-7), 100.0,
                      first_step=1e-18, first_step_label="1e-18"))
    thb, xb, full = buckled_state(device=device)
    cases.append(Case("buckled (Bu=10 run at 0.3 T), rest 0.7 T", (thb, xb), 10.0, t_final=0.7 * 0.09,
                      steps=1400, n_times=1401, max_evals=1401,
                      extra={"compare_final": full.q[0, -1]}))
    cases.append(Case("buckled (Bu=10 run at 0.3 T), full 0.9/Bu more", (thb, xb), 10.0, expect="flagged",
                      note="end-to-end 0.46 L at the restart, the drive closes 1.8 L over T: -1 L (reversed straight, infeasible beyond) at 0.81 T"))
    bad = paper[0].copy()
    bad[0, 5] = np.nan
    cases.append(Case("NaN in the initial state", (bad, x1), 100.0, expect="flagged", **api))
    return cases


# ----------------------------------------------------------------------------------------------
# measurements

def leading_finite(q, f):
    ok = np.all(np.isfinite(q), axis=-1) & np.all(np.isfinite(f), axis=-1)
    return len(ok) if ok.all() else int(np.argmin(ok))


def records_contract(q, f, status):
    """Status 0: every record finite.  Flagged: finite records, then only NaN (records from t = 0
    may hold a non-finite input state)."""
    k = leading_finite(q, f)
    if status == 0:
        return k == len(q)
    rest = np.all(np.isnan(q[max(k, 1):]), axis=-1) & np.all(np.isnan(f[max(k, 1):]), axis=-1)
    return k < len(q) and bool(rest.all())


def energy_balance(q, f, t, n, gamma, bu, a, clamp, max_evals=2000):
    """(max running energy-balance error / trapz|P|, min D / max|D|, evaluations) over the finite
    records after the first 5 %; (nan, nan, 0) when fewer than 5 records are usable."""
    from scipy.integrate import cumulative_trapezoid

    k = leading_finite(q, f)
    k0 = max(2, int(round(0.05 * (len(t) - 1))))
    idx = np.arange(k0, k)
    if len(idx) < 5:
        return math.nan, math.nan, 0
    if len(idx) > max_evals:
        stride = int(math.ceil(len(idx) / max_evals))
        idx = np.unique(np.append(idx[::stride], idx[-1]))
    diss = np.array([dissipation(q[j], rates(q[j], n, gamma, bu, a, clamp)[0], n, gamma) for j in idx])
    power = f[idx, 0] * (1 - a) * bu - f[idx, 2] * (1 + a) * bu
    e = elastic_energy(q[idx], clamp)
    tt = t[idx]
    run = cumulative_trapezoid(power - diss, tt, initial=0.0)
    scale = np.trapezoid(np.abs(power), tt)
    err = np.abs(e - e[0] - run).max() / scale
    return float(err), float(diss.min() / np.abs(diss).max()), len(idx)


NEWTON_TEST = "update"      # --newton-test: the Newton test of every run (docs/stability.md: update)


def run_case(c: Case, device, first_step=None):
    fs = c.first_step if first_step is None else first_step
    th, x1 = c.state
    return simulate(th, x1, RunParams(c.bu, c.a, c.clamp, c.gamma, c.T),
                    **options.split(scheme=c.scheme, steps=c.steps, first_step=fs, growth_m=c.growth_m,
                                    times=c.n_times, precision=c.precision, clamp_on=c.clamp_on,
                                    newton_test=NEWTON_TEST), device=device)


_warm = set()


def warm_up(n, precision, clamp_on, device):
    """Load (compile) the kernels of a configuration so that wall times exclude compilation."""
    key = (n, precision, bool(clamp_on), device)
    if key in _warm:
        return
    th, x1, _ = noise_state(n)
    simulate(th, x1, RunParams(100.0, 0.0, 1.0 if clamp_on else 0.0, 0.5, 0.009),
             **options.split(steps=10, growth_m=4, first_step=1e-6, times=2, precision=precision, clamp_on=clamp_on,
                             newton_test=NEWTON_TEST), device=device)
    _warm.add(key)


def measure(c: Case, device):
    warm_up(c.n, c.precision, c.clamp_on if c.clamp_on is not None else c.clamp != 0, device)
    t0 = time.perf_counter()
    try:
        r = run_case(c, device)
    except Exception as e:        # a crash is a finding: report it, do not stop the bench
        return dict(case=c, outcome=f"CRASH: {type(e).__name__}: {e}", cerr=math.nan, eb=math.nan,
                    dmin=math.nan, newton=-1, wall=time.perf_counter() - t0, contract=False, ok=False)
    q, f, t, st = r.q[0], r.forces[0], r.t[0], int(r.status[0])
    k = leading_finite(q, f)
    contract = records_contract(q, f, st)
    cerr = float(np.nanmax(end_error(q[:k], t[:k], c.bu, c.a))) if k > 1 else math.nan
    tol = CONSTRAINT_TOL[c.precision]
    if st == 0:
        held = contract and cerr < tol
        outcome = "held" if held else f"**NOT HELD** (status 0, constraint {cerr:.1e} L, finite records {k}/{len(q)})"
    else:
        where = (f"between t/T = {r.tau[k - 1]:.3g} and {r.tau[k]:.3g}" if 0 < k < len(q)
                 else "at the start")
        outcome = f"flagged ({st}: {STATUS_MESSAGES.get(st, '?')}) {where}"
        if not contract:
            outcome += " **records not NaN after failure**"
        held = contract and (k <= 1 or cerr < tol)     # k <= 1: failed before the first record
    eb, dmin, nev = energy_balance(q, f, t, c.n, c.gamma, c.bu, c.a, c.clamp, c.max_evals)
    note = c.note
    if "compare_final" in c.extra and st == 0:
        d = np.abs(nodes(q[-1]) - nodes(c.extra["compare_final"])).max()
        note = (note + "; " if note else "") + f"final nodes vs uninterrupted run: {d:.1e} L"
    if c.first_step is None:
        note = (note + "; " if note else "") + f"engine's first step {r.info['first_step']:.1e}"
    if np.isfinite(dmin) and dmin < -1e-12:
        note = (note + "; " if note else "") + f"**D < 0**: {dmin:.1e}"
    return dict(case=c, outcome=outcome, cerr=cerr, eb=eb, dmin=dmin, nev=nev, newton=int(r.newton_max[0]),
                wall=r.wall_s, contract=contract, ok=held, note=note, status=st, result=r)


def isolation_check(cases, device):
    """The N = 30 float64 cases of the default grid (steps 2000, 2001 records) in one batch
    (clamp compiled in, the smallest first step of the group), against each alone: bitwise."""
    group = [c for c in cases if c.n == 30 and c.precision == "float64" and c.steps == 2000
             and c.n_times == 2001 and c.scheme == "bdf3" and c.growth_m is None]
    fss = [c.first_step for c in group if c.first_step is not None]
    fs = min(fss)
    th = np.concatenate([c.state[0] for c in group])
    x1 = np.concatenate([c.state[1] for c in group])
    arr = lambda name: np.array([getattr(c, name) for c in group])
    tf = np.array([c.T for c in group])
    warm_up(30, "float64", True, device)
    batch = simulate(th, x1, RunParams(arr("bu"), arr("a"), arr("clamp"), arr("gamma"), tf),
                     **options.split(steps=2000, times=2001, first_step=fs, clamp_on=True, newton_test=NEWTON_TEST),
                     device=device)
    rows = []
    for i, c in enumerate(group):
        alone = run_case(replace(c, clamp_on=True), device, first_step=fs)
        same = (np.array_equal(alone.q[0], batch.q[i], equal_nan=True)
                and np.array_equal(alone.forces[0], batch.forces[i], equal_nan=True)
                and alone.status[0] == batch.status[i] and alone.newton_max[0] == batch.newton_max[i])
        rows.append((c.name, int(batch.status[i]), bool(same)))
    return fs, batch.wall_s, rows


def scan(scheme, n, bus, steps_list, device):
    """For each steps of steps_list (descending): one batch over ``bus`` (paper noise of N = n,
    T = 0.9 / Bu, the scene's first step, which does not depend on Bu when T = 0.9 / Bu).
    Returns {bu: [(steps, held, status, newton, final_dev)]}."""
    th, x1, fs = noise_state(n)
    runs = len(bus)
    thb, x1b = np.repeat(th, runs, 0), np.repeat(x1, runs, 0)
    bus = np.asarray(bus, dtype=float)
    warm_up(n, "float64", False, device)
    out = {float(b): [] for b in bus}
    ref = None
    for steps in steps_list:
        m = min(64, steps // 2)
        nt = max(d for d in range(1, 51) if steps % d == 0) + 1
        r = simulate(thb, x1b, RunParams(bus, 0.0, 0.0, 0.5, 0.9 / bus),
                     **options.split(scheme=scheme, steps=steps, growth_m=m, first_step=min(fs, 0.1 / steps),
                                     times=nt, newton_test=NEWTON_TEST), device=device)
        final = nodes(r.q[:, -1])
        if ref is None:
            ref = [None] * runs
        for i, b in enumerate(bus):
            q, f, t = r.q[i], r.forces[i], r.t[i]
            k = leading_finite(q, f)
            cerr = float(np.max(end_error(q[:k], t[:k], b, 0.0))) if k > 0 else math.nan
            held = r.status[i] == 0 and k == len(q) and cerr < CONSTRAINT_TOL["float64"]
            if held and ref[i] is None:
                ref[i] = final[i]          # the largest passing step count is the reference
            dev = float(np.abs(final[i] - ref[i]).max()) if held else math.nan
            out[float(b)].append((steps, bool(held), int(r.status[i]), int(r.newton_max[i]), dev, r.wall_s / runs))
    return out


# ----------------------------------------------------------------------------------------------
# report

def fmt(x, spec=".1e"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def region_rows(res, label):
    rows = []
    for key, entries in res.items():
        passing = [s for s, held, *_ in entries if held]
        smallest = min(passing) if passing else None
        # threshold: every step count >= it passes
        thr = None
        for s, held, *_ in entries:          # descending
            if not held:
                break
            thr = s
        pattern = " ".join(f"{s}{'✓' if h else '✗' + str(st)}" for s, h, st, *_ in entries)
        dev = {s: d for s, h, st, nm, d, w in entries}
        nmx = {s: nm for s, h, st, nm, d, w in entries}
        rows.append(f"| {label}={key:g} | {fmt(smallest, 'd') if smallest else 'none'} | "
                    f"{fmt(thr, 'd') if thr else 'none'} | "
                    f"{fmt(1.0 / smallest, '.2g') if smallest else '—'} | "
                    f"{fmt(dev.get(smallest)) if smallest else '—'} | {nmx.get(smallest, '—') if smallest else '—'} | "
                    f"{pattern} |")
    return rows


def write_report(path, device, results, iso, regions, elapsed, argv):
    lines = []
    dev_name = wp.get_device(device).name if device != "cpu" else (platform.processor() or platform.machine())
    lines += ["# Hard cases: numerical stability, measured", "",
              f"Generated by `python studies/stability.py {' '.join(argv)}` on "
              f"{datetime.datetime.now().strftime('%Y-%m-%d %H:%M')}; device `{device}` ({dev_name}, "
              f"{os.cpu_count()} CPU cores), Warp {wp.config.version}, numpy {np.__version__}; "
              f"total {elapsed / 60:.1f} min.", "",
              "Initial noise is the engine's own (Scene sampling, seed 0, run 0); first step `api` = "
              "`warp_filament.api.first_step(scene)`, `auto` = `simulate(first_step=None)` (estimated from "
              "the state).  Defaults: N = 30, a = 0, C = 0, gamma = 0.5, T = 0.9/Bu, bdf3, growth_m = 64, "
              f"float64, Newton test `{NEWTON_TEST}`.", "",
              f"* **held**: status 0, every record finite, ends on the drive to < "
              f"{CONSTRAINT_TOL['float64']:g} L (float64) / {CONSTRAINT_TOL['float32']:g} L (float32).",
              "* **flagged**: status != 0 with the engine's message; the interval says between which records "
              "it failed; records before are finite, after are NaN (checked).",
              "* **constraint**: max over records (before a failure) and both ends of "
              "`diagnostics.end_error`, units of L.",
              "* **energy**: max over records t_j of |E(t_j) - E(t_k0) - int_{t_k0}^{t_j} (P - D) dt| / "
              "int_{t_k0}^{T} |P| dt, trapezoid on the records, k0 = 5 % of the records, D from "
              "`reference.dissipation` (min D/max D >= 0 checked; a negative one is noted).  It includes the "
              "second-order quadrature error of the records: it is only meaningful with dense records "
              f"(it is not a pass criterion; < {ENERGY_TOL:g} is what the tests require where they check it).",
              "* **wall**: engine time of the run (`BatchResult.wall_s`, kernels already compiled), "
              "one run alone.", "",
              "## Cases", "",
              "| case | settings | outcome | max constraint error [L] | max energy-balance error | Newton max | wall [s] | notes |",
              "|---|---|---|---|---|---|---|---|"]
    for m in results:
        c = m["case"]
        eb = fmt(m["eb"]) + (f" ({m['nev']} rec)" if m.get("nev") else "")
        lines.append(f"| {c.name} | {c.settings()} | {m['outcome']} | {fmt(m['cerr'])} | {eb} | "
                     f"{m['newton']} | {m['wall']:.2f} | {m.get('note', '')} |")
    bad = [m for m in results if not m["ok"]]
    lines += ["", f"Cases: {len(results)}; held {sum(1 for m in results if m.get('status') == 0 and m['ok'])}, "
              f"flagged cleanly {sum(1 for m in results if m.get('status', 0) != 0 and m['ok'])}, "
              f"**contract violated: {len(bad)}**" + (": " + ", ".join(m['case'].name for m in bad) if bad else "") + "."]
    if iso is not None:
        fs, wall, rows = iso
        lines += ["", "## Batch isolation", "",
                  f"The {len(rows)} N = 30 float64 cases on the default grid (steps 2000, 2001 records), "
                  f"held and flagged mixed, integrated as one batch (clamp compiled in, first step {fs:.1e} "
                  f"for all, {wall:.1f} s) and each alone on the same grid: q, forces, status and Newton "
                  "counts compared bitwise.", "",
                  "| case | status in the batch | bitwise equal to alone |", "|---|---|---|"]
        for name, st, same in rows:
            lines.append(f"| {name} | {st} | {'yes' if same else '**NO**'} |")
    if regions:
        lines += ["", "## Stability region", "",
                  "Paper noise (seed 0), T = 0.9/Bu, a = 0, C = 0, gamma = 0.5; steps scanned downward with "
                  "growth_m = min(64, steps/2), first step = min(api, 0.1/steps), records = largest divisor of "
                  "steps <= 50, + 1.  A step count passes (✓) when the run finishes with status 0, all records "
                  "finite and the ends on the drive to < 1e-10 L; ✗k = status k.  *smallest* is the smallest "
                  "passing step count (largest step, dtau = 1/steps of the uniform part), *all pass from* the "
                  "smallest count above which every scanned count passes.  *dev* = max final node distance to "
                  "the run with the largest passing step count of the scan (an accuracy hint, units of L).", ""]
        for scheme, (by_bu, by_n) in regions.items():
            lines += [f"### {scheme}", "",
                      "| | smallest steps | all pass from | largest dtau | dev at smallest [L] | Newton max there | scan |",
                      "|---|---|---|---|---|---|---|"]
            lines += region_rows(by_bu, "N=30, Bu")
            lines += region_rows(by_n, "Bu=100, N")
            lines.append("")
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="docs/stability.md")
    p.add_argument("--quick", action="store_true", help="fewer cases, a reduced scan (no N = 100)")
    p.add_argument("--no-n200", action="store_true", help="skip the slow N = 200 case")
    p.add_argument("--no-scan", action="store_true")
    p.add_argument("--only", nargs="*", help="run only cases whose name contains one of these strings")
    p.add_argument("--newton-test", default="update", choices=list(NEWTON_TESTS),
                   help="Newton acceptance test of every run (default update: the test docs/stability.md was "
                        "measured with; the engine's default is carried)")
    args = p.parse_args(argv)
    global NEWTON_TEST
    NEWTON_TEST = args.newton_test
    wp.config.quiet = True
    wp.init()
    if args.device.startswith("cuda") and not wp.is_cuda_available():
        p.error("--device cuda: no CUDA device here")
    t_start = time.perf_counter()
    cases = build_cases(args.device, with_n200=not (args.no_n200 or args.quick), quick=args.quick)
    if args.only:
        cases = [c for c in cases if any(s in c.name for s in args.only)]
    results = []
    for c in cases:
        m = measure(c, args.device)
        results.append(m)
        print(f"{c.name:50s} {m['outcome'][:70]:70s} cerr {fmt(m['cerr'])} eb {fmt(m['eb'])} "
              f"newton {m['newton']} wall {m['wall']:.2f}s", flush=True)
    # the Scene layer refuses an exactly straight start before any kernel runs
    try:
        Scene(bu=100.0, noise_variance=0.0)
        print("Scene(noise_variance=0) accepted (expected a SceneError)", flush=True)
    except SceneError as e:
        print(f"Scene(noise_variance=0): SceneError: {e}", flush=True)
    iso = None
    if not args.only:
        iso = isolation_check(cases, args.device)
        print("isolation:", iso[2], flush=True)
    regions = {}
    if not args.no_scan:
        steps_list = [2000, 500, 125, 32] if args.quick else [4000, 2000, 1000, 500, 250, 125, 64, 32, 16]
        bus = [1e-3, 1.0, 100.0, 1e4] if args.quick else [1e-3, 0.1, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5]
        ns = [10] if args.quick else [10, 100]
        for scheme in ("bdf2", "bdf3"):
            by_bu = scan(scheme, 30, bus, steps_list, args.device)
            print(scheme, "Bu scan:", {b: [(s, h) for s, h, *_ in v] for b, v in by_bu.items()}, flush=True)
            by_n = {}
            for n in ns:
                by_n[n] = scan(scheme, n, [100.0], steps_list, args.device)[100.0]
            by_n[30] = by_bu.get(100.0)
            by_n = dict(sorted((k, v) for k, v in by_n.items() if v is not None))
            print(scheme, "N scan:", {k: [(s, h) for s, h, *_ in v] for k, v in by_n.items()}, flush=True)
            regions[scheme] = (by_bu, by_n)
    elapsed = time.perf_counter() - t_start
    write_report(args.out, args.device, results, iso, regions, elapsed, argv)
    print(f"wrote {args.out} ({elapsed / 60:.1f} min)")
    return 0 if all(m["ok"] for m in results) else 1


if __name__ == "__main__":
    sys.exit(main())
