"""Scene validation: every bad field gets a clear error naming it, never a traceback from Warp."""
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from warp_filament.scene import Scene, SceneError, initial_states, load_scene, scene_from_dict


@pytest.mark.parametrize("table, key, value, field", [
    ("filament", "n_segments", 2, "filament.n_segments"),
    ("filament", "n_segments", 3.5, "filament.n_segments"),
    ("filament", "gamma", 0.0, "filament.gamma"),
    ("filament", "gamma", -1.0, "filament.gamma"),
    ("filament", "gamma", float("nan"), "filament.gamma"),
    ("drive", "bu", 0.0, "drive.bu"),
    ("drive", "bu", -3.0, "drive.bu"),
    ("drive", "a", 1.5, "drive.a"),
    ("drive", "a", -0.1, "drive.a"),
    ("drive", "t_final", 0.0, "drive.t_final"),
    ("clamp", "c", -1.0, "clamp.c"),
    ("integrator", "scheme", "rk4", "integrator.scheme"),
    ("integrator", "uniform_steps", 0, "integrator.uniform_steps"),
    ("integrator", "precision", "float16", "integrator.precision"),
    ("integrator", "newton_test", "residual", "integrator.newton_test"),
    ("ensemble", "runs", 0, "ensemble.runs"),
    ("output", "times", 1, "output.times"),
    ("initial", "noise_variance", -1e-14, "initial.noise_variance"),
])
def test_bad_field_is_named(table, key, value, field):
    d = {"drive": {"bu": 1.0}}
    d.setdefault(table, {})[key] = value
    with pytest.raises(SceneError, match=field.replace(".", r"\.")):
        scene_from_dict(d)


def test_unknown_keys_and_tables_are_rejected():
    with pytest.raises(SceneError, match="drive.bux"):
        scene_from_dict({"drive": {"bux": 1.0}})
    with pytest.raises(SceneError, match=r"\[drives\]"):
        scene_from_dict({"drives": {"bu": 1.0}})
    with pytest.raises(SceneError, match="drive.bu is required"):
        scene_from_dict({"filament": {"n_segments": 10}})


def test_clamp_table_turns_clamp_on():
    assert scene_from_dict({"drive": {"bu": 1.0}}).clamp is None
    assert scene_from_dict({"drive": {"bu": 1.0}, "clamp": {"c": 100.0}}).clamp == 100.0


def test_straight_start_is_refused():
    with pytest.raises(SceneError, match="straight"):
        Scene(bu=1.0, noise_variance=0.0)


def test_initial_file_shape_is_checked(tmp_path):
    np.save(tmp_path / "q0.npy", np.zeros((3, 10)))
    s = Scene(bu=1.0, runs=2, n_segments=8, initial_file=str(tmp_path / "q0.npy"))
    with pytest.raises(SceneError, match=r"initial.file: expected shape \(runs, N\+2\) = \(2, 10\)"):
        initial_states(s)


def test_noise_streams_are_per_run():
    """Run i's start depends on (seed, i) only, not on the ensemble size."""
    a, _ = initial_states(Scene(bu=1.0, runs=2, seed=7))
    b, _ = initial_states(Scene(bu=1.0, runs=5, seed=7))
    c, _ = initial_states(Scene(bu=1.0, runs=2, seed=8))
    np.testing.assert_array_equal(a, b[:2])
    assert not np.allclose(a, c)
    # variance 1e-14 on theta_1 and on each alpha_j
    big, _ = initial_states(Scene(bu=1.0, runs=400, seed=3))
    q = np.diff(big, axis=1, prepend=0.0)
    assert abs(q.var() / 1e-14 - 1.0) < 0.05


def test_cli_reports_bad_scene_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(textwrap.dedent("""
        [filament]
        n_segments = 2
        [drive]
        bu = 1.0
    """))
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", "run", str(bad), "--out", str(tmp_path / "x.h5")],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert "filament.n_segments" in p.stderr and "Traceback" not in p.stderr


def test_load_scene_resolves_relative_initial_file(tmp_path):
    (tmp_path / "s.toml").write_text('[drive]\nbu = 2.0\n[initial]\nfile = "q0.npy"\n')
    s = load_scene(tmp_path / "s.toml")
    assert s.initial_file == str(tmp_path / "q0.npy") and s.t_end == pytest.approx(0.45)


def test_integrator_newton_keys_reach_the_engine():
    """integrator.newton_test from TOML reaches engine.simulate through the one scene-to-engine
    mapping (``api.simulate_kwargs`` as flat option keywords, ``api.engine_call`` the whole call;
    shared by run and sweep); unset, the engine's default (carried for the chain, update for the
    dense solver).  The retired integrator.solve_precision and onchip_layout are read with a
    RetiredKeyWarning and change nothing."""
    from warp_filament import options, run
    from warp_filament.api import engine_call, run_params, simulate_kwargs
    from warp_filament.scene import RetiredKeyWarning
    d = {"filament": {"n_segments": 6}, "drive": {"bu": 10.0},
         "integrator": {"uniform_steps": 40, "growth_m": 8, "newton_test": "rate"}, "output": {"times": 3}}
    sc = scene_from_dict(d)
    kw = simulate_kwargs(sc, first_step=None)
    assert kw["newton_test"] == "rate" and kw["times"] == 3
    assert not {"n_times", "solve_precision", "onchip_layout"} & set(kw)
    call = engine_call(sc, run_params(sc), np.arange(sc.runs), first_step=None)
    assert set(call) == {"params", "numerics", "physics", "save", "kernel"}
    assert isinstance(call["params"], options.RunParams) and call["numerics"].newton_test == "rate"
    assert call["save"].times == 3 and call["numerics"].steps == 40
    r = run(sc, device="cpu")
    assert r.info["newton_test"] == "rate" and r.info["solve_precision"] == "float64"   # CPU: unfused kernel
    assert r.info["variant"] == "unfused"
    retired = {**d, "integrator": {**d["integrator"], "solve_precision": "float32", "onchip_layout": "slim-global-t"}}
    with pytest.warns(RetiredKeyWarning) as rec:
        old = scene_from_dict(retired)
    assert sorted(str(w.message).split(" ")[0] for w in rec) == ["integrator.onchip_layout",
                                                                 "integrator.solve_precision"]
    assert old == sc
    default = Scene(bu=10.0, n_segments=6, steps=40, growth_m=8, output_times=3)
    assert default.newton_test is None and simulate_kwargs(default, first_step=None)["newton_test"] is None
    assert run(default, device="cpu").info["newton_test"] == "carried"
    assert run(Scene(**{**default.to_dict(), "solver": "dense"}), device="cpu").info["newton_test"] == "update"
