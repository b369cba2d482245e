"""Hard cases stay numerically stable (a fast subset of studies/stability.py -> docs/stability.md).

For every case the run either
  * holds: status 0, no NaN/Inf anywhere in its records, both ends on the prescribed drive to
    < 1e-10 L (float64; 5e-6 L in float32) relative to the initial end positions, and the energy
    balance dE/dt = P - D (D >= 0) holds on the records (independent dense assembly of model.md);
  * or is flagged: status != 0, finite records up to the failure and only NaN after it,
and the other runs of its batch are unaffected: bitwise equal to running them without it.
Some cases must hold (expected "held"), some cannot (an exactly straight start, a drive that no
inextensible filament can follow, a NaN start: "flagged"), and for some either outcome is
acceptable (a step too large, a robustness limit of the start: "either"), as measured in
docs/stability.md.
"""
import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from conftest import DEVICES
from warp_filament import Scene
from warp_filament.api import first_step as scene_first_step
from warp_filament.diagnostics import elastic_energy, end_error, nodes
from warp_filament.engine import simulate
from warp_filament.options import Kernel, Numerics, RunParams, SaveAt, split
from warp_filament.reference import dissipation, rates
from warp_filament.scene import SceneError, initial_states

CONSTRAINT_TOL = {"float64": 1e-10, "float32": 5e-6}
ENERGY_TOL = 1e-2                  # of int |P| dt; includes the records' trapezoid error


def paper_state(n=30, var=1e-14, bu=100.0):
    """Run 0 of the engine's own noise (Scene sampling) and the scene's first step."""
    sc = Scene(bu=bu, n_segments=n, noise_variance=var)
    th, x1 = initial_states(sc)
    return th[0], x1[0], scene_first_step(sc)


def sine_state(n, k, eps):
    """theta_1 = 0, alpha_j = eps sin(k pi s_j), s_j = (j - 1) / N, j = 2..N."""
    alpha = eps * np.sin(k * np.pi * np.arange(1, n) / n)
    return np.concatenate([[0.0], np.cumsum(alpha)])


def leading_finite(q, f):
    ok = np.all(np.isfinite(q), axis=-1) & np.all(np.isfinite(f), axis=-1)
    return len(ok) if ok.all() else int(np.argmin(ok))


def energy_error(q, f, t, n, gamma, bu, a, clamp, every=1):
    """(max_j |E(t_j) - E(t_k0) - int_{t_k0}^{t_j} (P - D)| / int |P|, min D / max D) over the
    records after the first 5 % (the singular start), D at every ``every``-th record."""
    k0 = max(2, int(round(0.05 * (len(t) - 1))))
    idx = np.unique(np.append(np.arange(k0, len(t), every), len(t) - 1))
    diss = np.array([dissipation(q[j], rates(q[j], n, gamma, bu, a, clamp)[0], n, gamma) for j in idx])
    power = f[idx, 0] * (1 - a) * bu - f[idx, 2] * (1 + a) * bu     # f_0 . v_0 + f_N . v_N
    e = elastic_energy(q[idx], clamp)
    run = cumulative_trapezoid(power - diss, t[idx], initial=0.0)
    return np.abs(e - e[0] - run).max() / np.trapezoid(np.abs(power), t[idx]), diss.min() / diss.max()


def assert_held(r, i, bu, a, clamp, gamma, precision="float64", energy=True, every=1):
    q, f, t = r.q[i], r.forces[i], r.t[i]
    assert r.status[i] == 0
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(f)) and np.all(np.isfinite(t))
    err = end_error(q, t, bu, a).max()
    assert err < CONSTRAINT_TOL[precision], err
    if energy:
        eb, dmin = energy_error(q, f, t, q.shape[-1] - 2, gamma, bu, a, clamp, every)
        assert dmin >= -1e-12, dmin
        assert eb < ENERGY_TOL, eb


def assert_flagged(r, i):
    """status != 0; records finite up to the failure (a non-finite start excepted), NaN after."""
    q, f = r.q[i], r.forces[i]
    assert r.status[i] != 0
    k = leading_finite(q, f)
    assert k < len(q)
    assert np.all(np.isnan(q[max(k, 1):])) and np.all(np.isnan(f[max(k, 1):]))
    return k


def assert_same(r, i, alone, j=0):
    for name in ("q", "forces"):
        a, b = getattr(r, name)[i], getattr(alone, name)[j]
        assert np.array_equal(a, b, equal_nan=True), name
    assert r.status[i] == alone.status[j] and r.newton_max[i] == alone.newton_max[j]


def run_batch(cases, *, device, **kw):
    """cases: dicts with th (N,), x1 (2,), bu, a, clamp, gamma, T."""
    col = lambda key: np.array([c[key] for c in cases])
    return simulate(np.stack(col("th")), np.stack(col("x1")),
                    RunParams(col("bu"), col("a"), col("clamp"), col("gamma"), col("T")), **split(**kw), device=device)


def check_batch(cases, r, *, device, precision="float64", energy=True, every=1, **kw):
    """Assert each case's contract, then the isolation: the runs that held, integrated again
    without the others, and each other run alone, are bitwise equal to the batch."""
    held, other = [], []
    for i, c in enumerate(cases):
        if r.status[i] == 0:
            assert c["expect"] in ("held", "either"), (c["name"], "held but expected flagged")
            assert_held(r, i, c["bu"], c["a"], c["clamp"], c["gamma"], precision, energy, every)
            held.append(i)
        else:
            assert c["expect"] in ("flagged", "either"), (c["name"], "flagged", r.status[i])
            assert_flagged(r, i)
            if "fail_tau" in c:
                k = leading_finite(r.q[i], r.forces[i])
                lo, hi = c["fail_tau"]
                assert lo <= r.tau[k - 1] and r.tau[k] <= hi, (r.tau[k - 1], r.tau[k])
            other.append(i)
    if other and held:
        sub = run_batch([cases[i] for i in held], device=device, precision=precision, **kw)
        for j, i in enumerate(held):
            assert_same(r, i, sub, j)
    for i in other:
        assert_same(r, i, run_batch([cases[i]], device=device, precision=precision, **kw))
    return held, other


def case(name, th, x1, bu, expect="held", a=0.0, clamp=0.0, gamma=0.5, T=None, **extra):
    return dict(name=name, th=np.asarray(th, float), x1=np.asarray(x1, float), bu=bu, a=a, clamp=clamp,
                gamma=gamma, T=0.9 / bu if T is None else T, expect=expect, **extra)


@pytest.fixture(scope="module", params=DEVICES)
def dev(request):
    return request.param


@pytest.fixture(scope="module")
def main_batch(dev):
    """N = 30, float64, clamp compiled in, default grid (bdf3, 2000 steps) with the first step of
    the smallest noise in the batch, 201 records."""
    th, x1, _ = paper_state()
    th30, x30, fs30 = paper_state(var=1e-30)
    # strongly buckled start: a Bu = 10 run stopped at 0.3 of its final time
    part = simulate(th[None], x1[None], RunParams(10.0, 0.0, 0.0, 0.5, 0.027),
                    numerics=Numerics(first_step=scene_first_step(Scene(bu=10.0, t_final=0.027))),
                    save=SaveAt(times=11), device=dev)
    qb = part.q[0, -1]
    nan_start = th.copy()
    nan_start[5] = np.nan
    cases = [
        case("Bu=1e-3 (default steps)", th, x1, 1e-3, "either"),
        case("Bu=1e2", th, x1, 100.0),
        case("Bu=1e4", th, x1, 1e4),
        case("Bu=1e5", th, x1, 1e5),
        case("clamp C=1e4, Bu=10", th, x1, 10.0, clamp=1e4),
        case("a=1, Bu=1e3", th, x1, 1e3, a=1.0),
        case("gamma=0.1", th, x1, 100.0, gamma=0.1),
        case("gamma=1", th, x1, 100.0, gamma=1.0),
        case("gamma=2", th, x1, 100.0, gamma=2.0),
        # end-to-end -1 L (straight, reversed) at t = 1/Bu (tau = 1/9): no inextensible filament follows beyond
        case("T=0.99/Bu (ends nearly reversed)", th, x1, 100.0, "either", T=0.0099),
        case("straight", np.zeros(30), np.zeros(2), 100.0, "flagged"),
        case("sine k=3, eps=1e-7", sine_state(30, 3, 1e-7), np.zeros(2), 100.0),
        case("sine k=1, eps=1e-7", sine_state(30, 1, 1e-7), np.zeros(2), 100.0, "either"),
        case("buckled, rest 0.7 T", np.cumsum(qb[2:]), qb[:2], 10.0, T=0.063),
        case("noise var 1e-30", th30, x30, 100.0),
        case("NaN start", nan_start, x1, 100.0, "flagged"),
    ]
    kw = dict(steps=2000, times=201, first_step=fs30, clamp_on=True)
    return cases, run_batch(cases, device=dev, **kw), kw


def test_hard_cases_hold_or_are_flagged_without_touching_neighbours(main_batch, dev):
    cases, r, kw = main_batch
    held, other = check_batch(cases, r, device=dev, **kw)
    names = {cases[i]["name"] for i in held}
    assert {"Bu=1e2", "Bu=1e5", "noise var 1e-30", "buckled, rest 0.7 T"} <= names
    assert r.status[[c["name"] for c in cases].index("straight")] == 3          # singular, not NaN silently
    assert r.status[[c["name"] for c in cases].index("NaN start")] == 2


def test_buckled_restart_continues_the_original_run(main_batch, dev):
    """Restarting from the recorded state at 0.3 T ends where the uninterrupted run ends."""
    cases, r, _ = main_batch
    th, x1, fs = paper_state(bu=10.0)
    full = simulate(th[None], x1[None], RunParams(10.0, 0.0, 0.0, 0.5, 0.09), numerics=Numerics(first_step=fs),
                    save=SaveAt(times=11), device=dev)
    i = [c["name"] for c in cases].index("buckled, rest 0.7 T")
    assert np.abs(nodes(r.q[i, -1]) - nodes(full.q[0, -1])).max() < 1e-6


def test_small_noise_start_gets_a_suitable_first_step(dev):
    """Noise 1e-30: the scene's first step and the engine's estimate (first_step=None) both
    resolve the onset (16 decades earlier than for the paper's noise) and agree on the result;
    the paper noise's first step is 1e16 times too large for it: held or flagged, never silent NaN."""
    th, x1, fs = paper_state(var=1e-30)
    _, _, fs_paper = paper_state()
    assert fs == pytest.approx(1e-16 * fs_paper)
    cases = [case("api", th, x1, 100.0)]
    r_api = run_batch(cases, device=dev, steps=1000, times=101, first_step=fs)
    r_auto = run_batch(cases, device=dev, steps=1000, times=101, first_step=None)
    assert r_auto.info["first_step"] < 1e-30
    for r in (r_api, r_auto):
        assert_held(r, 0, 100.0, 0.0, 0.0, 0.5, every=2)
    assert np.abs(nodes(r_api.q[0, -1]) - nodes(r_auto.q[0, -1])).max() < 1e-3
    r_bad = run_batch(cases, device=dev, steps=1000, times=101, first_step=fs_paper)
    if r_bad.status[0] == 0:
        assert_held(r_bad, 0, 100.0, 0.0, 0.0, 0.5, energy=False)
    else:
        assert_flagged(r_bad, 0)


def test_low_bu_holds_with_enough_steps(dev):
    """Bu = 1e-3 over T = 0.9/Bu: the flip after the ends cross needs more than the default steps."""
    th, x1, fs = paper_state()
    r = run_batch([case("Bu=1e-3", th, x1, 1e-3)], device=dev, steps=8000, times=2001, first_step=fs)
    assert_held(r, 0, 1e-3, 0.0, 0.0, 0.5)


def test_too_large_steps_hold_or_are_flagged(dev):
    th, x1, fs = paper_state()
    for steps, m in ((20, 8), (10, 4), (4, 2)):
        cases = [case(f"Bu={bu:g}", th, x1, bu, "either") for bu in (1.0, 100.0, 1e4)]
        cases.append(case("straight", np.zeros(30), np.zeros(2), 100.0, "flagged"))
        kw = dict(steps=steps, growth_m=m, times=steps + 1, first_step=fs)
        # steps + 1 records are too few for a meaningful energy quadrature: not checked here
        check_batch(cases, run_batch(cases, device=dev, **kw), device=dev, energy=False, **kw)


def test_float32(dev):
    """float32 from the paper's noise: the dense LU holds the constraints to float32 round-off;
    the chain solver flags it singular (the axial tip compliance of a nearly straight filament,
    O(theta^2) ~ 1e-14, is below float32's resolution) and holds from a buckled start.  A noise
    (1e-30) or a first step (4e-34) far below float32's reach is flagged or holds, never NaN."""
    th, x1, fs = paper_state()
    th30, x30, fs30 = paper_state(var=1e-30)
    cases = [case("Bu=100", th, x1, 100.0), case("Bu=1e4", th, x1, 1e4),
             case("straight", np.zeros(30), np.zeros(2), 100.0, "flagged")]
    kw = dict(steps=1000, times=201, first_step=fs, solver="dense")
    r = run_batch(cases, device=dev, precision="float32", **kw)
    check_batch(cases, r, device=dev, precision="float32", **kw)
    assert r.status[0] == 0 and r.status[1] == 0
    part = simulate(th[None], x1[None], RunParams(10.0, 0.0, 0.0, 0.5, 0.027), numerics=Numerics(first_step=fs),
                    save=SaveAt(times=2), device=dev)
    qb = part.q[0, -1]
    cases = [case("Bu=100", th, x1, 100.0, "either"),
             case("buckled, rest 0.7 T", np.cumsum(qb[2:]), qb[:2], 10.0, T=0.063)]
    kw = dict(steps=1000, times=201, first_step=fs, solver="chain")
    r = run_batch(cases, device=dev, precision="float32", **kw)
    check_batch(cases, r, device=dev, precision="float32", **kw)
    assert r.status[1] == 0
    cases = [case("noise var 1e-30", th30, x30, 100.0, "either"), case("Bu=100", th, x1, 100.0, "either")]
    kw = dict(steps=1000, times=201, first_step=fs30)
    r = run_batch(cases, device=dev, precision="float32", **kw)
    check_batch(cases, r, device=dev, precision="float32", **kw)


def test_n100_at_bu_1e3(dev):
    th, x1, fs = paper_state(n=100)
    r = run_batch([case("N=100", th, x1, 1e3)], device=dev, steps=500, times=101, first_step=fs)
    assert_held(r, 0, 1e3, 0.0, 0.0, 0.5)


def test_scene_refuses_a_straight_start():
    with pytest.raises(SceneError, match="straight"):
        Scene(bu=100.0, noise_variance=0.0)


def test_drive_past_full_reversal_is_refused_up_front():
    """T = 9/Bu (10x the paper): at t = 1/Bu the ends are one length apart on the other side, so no
    inextensible filament can follow; the engine and the scene refuse it with a clear message."""
    from warp_filament.scene import SceneError

    th, x1, _ = paper_state()
    with pytest.raises(ValueError, match="Bu \\* t_final \\* max D must be < 1"):
        simulate(th[None], x1[None], RunParams(100.0, 0.0, 0.0, 0.5, 0.09), device="cpu")
    with pytest.raises(SceneError, match="drive.t_final"):
        Scene(bu=100.0, t_final=0.09)


def test_batch_larger_than_the_memory_budget_runs_in_sub_batches():
    """A batch that does not fit the device memory budget is split into sub-batches on the same
    grid; the records are bitwise those of the whole batch (the budget is forced small here)."""
    from warp_filament.engine import bytes_per_run

    th, x1 = initial_states(Scene(bu=50.0, runs=7))
    p = RunParams(50.0, 0.2, 0.0, 0.5, 0.018)
    kw = dict(numerics=Numerics(steps=200, growth_m=8), save=SaveAt(times=5), device="cpu")
    whole = simulate(th, x1, p, **kw)
    parts = simulate(th, x1, p, kernel=Kernel(max_bytes=3 * bytes_per_run(30, 5 + 1)), **kw)   # 5 records + the settle state
    assert parts.info["sub_batches"] == 3 and "sub_batches" not in whole.info
    for name in ("q", "forces", "status", "newton_max", "grid", "settle_q"):
        assert np.array_equal(getattr(whole, name), getattr(parts, name), equal_nan=True), name
