"""Every door of 3D goes through the validation, size guards and preflight of 2D (issue 37): bad
arguments of ``engine3d.simulate3d`` refused with the scene's keys, the engine's device / progress
arguments (``engine.simulate`` too), the 3D memory and disk estimates used before anything is
allocated or computed, and those estimates checked against measured sizes (CPU device)."""
import os
import tracemalloc

import numpy as np
import pytest
import warp as wp

from warp_filament import api, validate
from warp_filament.cli import main
from warp_filament.engine import bytes_per_run, simulate
from warp_filament.engine3d import bytes_per_run3d, simulate3d, start_quaternions
from warp_filament.options import Kernel, Numerics, RunParams, SaveAt, split
from warp_filament.scene import Scene, initial_states3d
from warp_filament.validate import SceneError

N = 8


def _p0(runs=2, n=N, var=1e-6):
    rng = np.random.default_rng(1)
    return start_quaternions(rng.normal(0, np.sqrt(var), (runs, n)), rng.normal(0, np.sqrt(var), (runs, n)))


def _call(**kw):
    """simulate3d of two runs with ``kw`` replacing the valid defaults (a refusal comes before compiling)."""
    args = dict(p0=_p0(), x1=np.zeros((2, 3)), bu=10.0, a=0.2, clamp=0.0, gamma=0.5, t_final=0.09, steps=40,
                growth_m=8, times=3, device="cpu")
    args.update({"times" if k == "n_times" else k: v for k, v in kw.items()})
    p0, x1, device, progress = (args.pop(k, None) for k in ("p0", "x1", "device", "progress"))
    params = RunParams(*(args.pop(k) for k in ("bu", "a", "clamp", "gamma", "t_final")))
    return simulate3d(p0, x1, params, **split(**args), device=device, progress=progress)


BAD = [
    (dict(gamma=1e6), "filament.gamma must be <= 100"),
    (dict(gamma=0.0), "filament.gamma must be > 0"),
    (dict(gamma=[0.5, 200.0]), r"filament.gamma must be <= 100.0, got 200.0 \(run 1\)"),
    (dict(t_final=0.2), r"drive.t_final: Bu \* t_final \* max D must be < 1"),
    (dict(t_final=0.0), "drive.t_final must be > 0"),
    (dict(max_newton=0), "integrator.max_newton must be >= 1"),
    (dict(max_newton=5000), "integrator.max_newton must be <= 1000"),
    (dict(max_newton=2.5), "integrator.max_newton must be an integer"),
    (dict(bu="10"), "drive.bu must be a number"),
    (dict(bu=-1.0), "drive.bu must be > 0"),
    (dict(bu=1 + 0j), "drive.bu must be a number"),
    (dict(bu=[1.0, 2.0, 3.0]), r"drive.bu must be a number or an array of shape \(2,\)"),
    (dict(bu=True), "drive.bu must be a number"),
    (dict(a=1.5), "drive.a must be <= 1"),
    (dict(clamp=-1.0), "clamp.c must be >= 0"),
    (dict(twist_ratio=0.0), "filament.twist_ratio must be > 0"),
    (dict(spin_drag=float("nan")), "filament.spin_drag must be finite"),
    (dict(end_moment=float("inf")), "filament.end_moment must be finite"),
    (dict(twist_bc="held", end_moment=1.0), "filament.end_moment needs filament.twist_bc = 'free'"),
    (dict(p0=_p0().astype(complex)), "p0 .*must be an array of real numbers"),
    (dict(p0=_p0()[..., :3]), r"p0 .*must have shape \(any, any, 4\)"),
    (dict(p0=_p0(n=2)), "filament.n_segments must be >= 3"),
    (dict(p0=2 * _p0()), "p0 must hold unit quaternions"),
    (dict(x1=np.zeros((2, 2))), r"x1 .*must have shape \(2, 3\)"),
    (dict(x1=np.full((2, 3), np.nan)), "x1 must be finite"),
    (dict(x1=np.zeros((2, 3), complex)), "x1 .*must be an array of real numbers"),
    (dict(steps=40.5), r"integrator\.(uniform_)?steps must be an integer"),
    (dict(steps=41), "must be a multiple of output.times - 1"),
    (dict(n_times=1), "output.times must be >= 2"),
    (dict(growth_m=0), "integrator.growth_m must be >= 1"),
    (dict(log_times=-1), "output.log_times must be >= 0"),
    (dict(first_step=1e-200), "integrator.first_step: the first step 1e-200"),
    (dict(first_step=0.5), "integrator.first_step must be < 1/steps"),
    (dict(scheme="rk4"), "integrator.scheme must be one of"),
    (dict(solver="lu"), "integrator.solver must be one of"),
    (dict(precision="mixed"), "integrator.precision must be one of 'float64', 'float32'"),
    (dict(twist_bc="clamped"), "filament.twist_bc must be one of"),
    (dict(newton_rtol=0.0), "simulate3d: newton_rtol must be > 0"),
    (dict(newton_keep=2.0), "simulate3d: newton_keep must be <= 1"),
    (dict(chunk_steps=0), "simulate3d: chunk_steps must be >= 1"),
    (dict(forces="yes"), "output.forces must be true or false"),
    (dict(clamp_on=1), "simulate3d: clamp_on must be true or false"),
    (dict(max_bytes=-5), "simulate3d: max_bytes must be >= 1"),
    (dict(device=3), "simulate3d: device must be None, 'cpu', 'cuda' or 'cuda:i', got 3"),
    (dict(device="gpu"), "simulate3d: device must be"),
    (dict(progress=3), "simulate3d: progress must be None or a callable"),
    # a start so nearly straight that the automatic first step would overflow the scheme tables
    (dict(p0=_p0(var=1e-180)), "simulate3d: p0 .*automatic one.*below"),
    # the fields of the typed options that only the 2D engine reads
    (dict(newton_test="fast"), "integrator.newton_test must be one of"),
    (dict(predictor_extra=1), "simulate3d: numerics.predictor_extra is not an option of the 3D engine"),
    (dict(kt=1e-3), "simulate3d: physics.kt is not an option of the 3D engine"),
    (dict(protocol="ramp", protocol_time=0.5), "simulate3d: physics.protocol is not an option"),
    (dict(variant="global"), "simulate3d: kernel.variant is not an option of the 3D engine"),
    (dict(run_fastest="yes"), "simulate3d: run_fastest must be true or false"),
]


@pytest.mark.parametrize("kw, match", BAD, ids=[str(i) for i in range(len(BAD))])
def test_simulate3d_refuses_what_2d_refuses(kw, match):
    with pytest.raises(SceneError, match=match):
        _call(**kw)


@pytest.mark.parametrize("call, name, cls", [
    (dict(params=(10.0, 0.2, 0.0, 0.5, 0.09)), "params", "RunParams"),
    (dict(numerics={"steps": 40}), "numerics", "Numerics"),
    (dict(physics=Kernel()), "physics", "Physics"),
    (dict(save=3), "save", "SaveAt"),
    (dict(kernel="onchip"), "kernel", "Kernel"),
    (dict(rod={"twist_bc": "held"}), "rod", "Rod"),
])
def test_simulate3d_refuses_a_wrong_options_type_naming_it(call, name, cls):
    """simulate3d takes the option objects of engine.simulate and options.Rod: a wrong type is a
    one-line SceneError naming the argument and its class; noise seeds are refused (no noise in 3D);
    a 2D call refuses the 3D kernel field run_fastest."""
    kw = {"params": RunParams(10.0, 0.2, 0.0, 0.5, 0.09), "numerics": Numerics(steps=40, growth_m=8),
          "save": SaveAt(times=3), **call}
    with pytest.raises(SceneError, match=rf"^simulate3d: {name} must be an options\.{cls}, got") as e:
        simulate3d(_p0(), np.zeros((2, 3)), kw.pop("params"), **kw, device="cpu")
    assert "\n" not in str(e.value)
    with pytest.raises(SceneError, match="simulate3d: params.seeds is not an option of the 3D engine"):
        simulate3d(_p0(), np.zeros((2, 3)), RunParams(10.0, seeds=[1, 2]), device="cpu")
    with pytest.raises(SceneError, match="simulate: kernel.run_fastest is an option of the 3D engine"):
        simulate(np.full((1, N), 1e-3), np.zeros((1, 2)), RunParams(bu=10.0), kernel=Kernel(run_fastest=True),
                 device="cpu")


@pytest.mark.parametrize("kw, match", [(dict(device=3), "simulate: device must be None"),
                                        (dict(device=["cpu"]), "simulate: device must be"),
                                        (dict(progress=3), "simulate: progress must be None or a callable")])
def test_engine_simulate_checks_device_and_progress(kw, match):
    with pytest.raises(SceneError, match=match):
        simulate(np.full((1, N), 1e-3), np.zeros((1, 2)), RunParams(bu=10.0), **kw)


def _scene(**kw):
    d = dict(bu=20.0, n_segments=16, dimension=3, runs=64, steps=200, output_times=21)
    return Scene(**{**d, **kw})


def test_run3d_doors(monkeypatch):
    """api.run with a 3D scene: device, progress and states checked (the 3D shapes), the scene a Scene."""
    sc = _scene(runs=2)
    with pytest.raises(SceneError, match="device"):
        api.run(sc, device=3)
    with pytest.raises(SceneError, match="progress must be True or False"):
        api.run(sc, progress=3)
    with pytest.raises(SceneError, match=r"states: p0 must have shape \(2, 16, 4\)"):
        api.run(sc, device="cpu", states=(np.zeros((2, 16)), np.zeros((2, 3))))
    with pytest.raises(SceneError, match=r"states: x1 must have shape \(2, 3\)"):
        api.run(sc, device="cpu", states=(initial_states3d(sc)[0], np.zeros((2, 2))))
    with pytest.raises(SceneError, match="scene must be a warp_filament.Scene"):
        api.run({"bu": 20.0, "dimension": 3})


def test_3d_memory_guard_uses_the_3d_estimates(monkeypatch):
    """check_memory(dimension=3): the host estimate of host_bytes(dimension=3), the 'at most X runs fit'
    exact, the device estimate engine3d.bytes_per_run3d (not the 2D one), and simulate3d refuses an
    oversized batch before allocating (host memory reported as 1 GB)."""
    n, rec, steps = 30, 101, 1000
    budget = validate.host_bytes(5000, n, rec, steps, 3)
    with pytest.raises(SceneError, match="ensemble.runs = 6000: .* at most (\\d+) runs fit") as e:
        validate.check_memory(6000, n, rec, steps, host_budget=budget, dimension=3)
    fits = int(e.value.args[0].split("at most ")[1].split()[0])
    assert validate.host_bytes(fits, n, rec, steps, 3) <= budget < validate.host_bytes(fits + 1, n, rec, steps, 3)
    one3, one2 = bytes_per_run3d(n, rec), bytes_per_run(n, rec)
    assert one3 > 2 * one2
    dev = (one2 + one3) // 2 + 20 * (steps + 256) * 8
    validate.check_memory(1, n, rec, steps, device_budget=dev, dimension=2)          # 2D: one run fits
    with pytest.raises(SceneError, match="one run"):
        validate.check_memory(1, n, rec, steps, device_budget=dev, dimension=3)
    held = bytes_per_run3d(n, rec, held=True) + 20 * (steps + 256) * 8 - 1
    validate.check_memory(1, n, rec, steps, device_budget=held, dimension=3)
    with pytest.raises(SceneError, match="one run"):
        validate.check_memory(1, n, rec, steps, device_budget=held, dimension=3, held=True)

    monkeypatch.setattr(validate, "available_host_memory", lambda: 1 << 30)
    with pytest.raises(SceneError, match="ensemble.runs = 2: the records .* host memory"):
        _call(steps=2_000_000, n_times=1_000_001, growth_m=8)


def test_3d_preflight_uses_the_3d_store_estimate_and_refuses_a_full_disk(tmp_path, monkeypatch):
    """preflight_run of a 3D scene: store_bytes(dimension = 3), host_bytes(dimension = 3); a full disk
    refuses run3d_to_store (and api.run_to_store, the CLI) before it computes: nothing written."""
    sc = _scene()
    est = validate.preflight_run(sc, tmp_path / "a.h5", device="cpu")
    assert est["store_bytes"] == validate.store_bytes(64, 16, 21, 200, True, dimension=3)
    assert est["store_bytes"] > validate.store_bytes(64, 16, 21, 200, True)           # not the 2D layout
    assert est["host_bytes"] == validate.host_bytes(64, 16, 21, 200, 3)

    class Usage:
        free = est["store_bytes"] // 2

    monkeypatch.setattr(validate.shutil, "disk_usage", lambda p: Usage)

    def boom(*a, **k):
        raise AssertionError("computed before the disk was checked")

    from warp_filament import engine3d

    monkeypatch.setattr(engine3d, "simulate3d", boom)
    for run in (api.run_to_store,):
        with pytest.raises(SceneError, match="the store needs ~.* and the disk has"):
            run(sc, tmp_path / "a.h5", device="cpu")
    toml = tmp_path / "s.toml"
    toml.write_text('[filament]\nn_segments = 16\ndimension = 3\n[drive]\nbu = 20.0\n[ensemble]\nruns = 64\n'
                    '[output]\ntimes = 21\n')
    assert main(["run", str(toml), "--out", str(tmp_path / "a.h5"), "--device", "cpu"]) == 2
    assert os.listdir(tmp_path) == ["s.toml"]


def test_3d_bad_scene_through_the_cli(tmp_path, capsys):
    toml = tmp_path / "s.toml"
    toml.write_text('[filament]\nn_segments = 10\ndimension = 3\ngamma = 1e6\n[drive]\nbu = 20.0\n')
    assert main(["run", str(toml), "--out", str(tmp_path / "a.h5"), "--device", "cpu"]) == 2
    assert "filament.gamma" in capsys.readouterr().err
    assert not (tmp_path / "a.h5").exists()


def test_3d_estimates_against_measured_sizes(tmp_path, monkeypatch):
    """The estimates against what a 3D run really takes (64 runs, N = 16, 21 records):
    * disk: the written store's size <= store_bytes(dimension = 3) <= 1.5x the size (the estimate
      counts the datasets uncompressed plus 256 KiB of metadata);
    * host: tracemalloc's peak of run_to_store (records, classes, store) <= host_bytes(dimension = 3)
      <= 3x the peak, and the engine call alone stays below it too;
    * device: the bytes of the warp arrays simulate3d allocates per run (difference of an 8- and a
      24-run batch) within 5 % of bytes_per_run3d."""
    sc = _scene()
    api.run_to_store(sc, tmp_path / "warm.h5", device="cpu")            # compiled, caches filled
    tracemalloc.start()
    try:
        api.run_to_store(sc, tmp_path / "a.h5", device="cpu")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    est = validate.preflight_run(sc, device="cpu")
    size = os.path.getsize(tmp_path / "a.h5")
    assert size <= est["store_bytes"] <= 1.5 * size, (size, est["store_bytes"])
    assert peak <= est["host_bytes"] <= 3 * peak, (peak, est["host_bytes"])

    p0, x1 = initial_states3d(sc)
    kw = api.simulate_kwargs(sc, first_step=None)
    tracemalloc.start()
    try:
        simulate3d(p0, x1, RunParams(sc.bu, sc.a, 0.0, sc.gamma, sc.t_end), **split(**kw), device="cpu")
        peak_engine = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak_engine <= est["host_bytes"]

    zeros, array = wp.zeros, wp.array
    total, inside = [0], [False]

    def counted(make):
        def f(*a, **k):
            outer = not inside[0]
            inside[0] = True
            try:
                arr = make(*a, **k)
            finally:
                inside[0] = not outer
            if outer:
                total[0] += arr.capacity
            return arr
        return f

    monkeypatch.setattr(wp, "zeros", counted(zeros))
    monkeypatch.setattr(wp, "array", counted(array))
    used = {}
    for runs in (8, 24):
        total[0] = 0
        simulate3d(p0[:runs], x1[:runs], RunParams(sc.bu, sc.a, 0.0, sc.gamma, sc.t_end), **split(**kw), device="cpu")
        used[runs] = total[0]
    per = (used[24] - used[8]) / 16
    assert abs(per / bytes_per_run3d(16, 21) - 1) < 0.05, (per, bytes_per_run3d(16, 21))
