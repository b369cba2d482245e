"""The typed options of engine.simulate (warp_filament.options): each flat keyword has one owner
(``options.split``), simulate checks the types of its option objects, the retired scene keys are
read with a warning, and the kernel variant table (``variants.choose``)."""
from dataclasses import fields

import numpy as np
import pytest

from warp_filament import variants
from warp_filament.effects import switches
from warp_filament.engine import simulate
from warp_filament.options import Kernel, Numerics, Physics, Rod, RunParams, SaveAt, split
from warp_filament.scene import RetiredKeyWarning, SceneError, load_scene


def test_split_routes_each_field_to_its_object():
    """Every field of Numerics, Physics, SaveAt, Kernel and Rod (3D), given flat, lands in its own
    object and nowhere else; the others keep their defaults.  "rod" is there only where a Rod field
    is named (engine.simulate takes none)."""
    owners = {"numerics": Numerics, "physics": Physics, "save": SaveAt, "kernel": Kernel}
    assert split() == {name: cls() for name, cls in owners.items()}
    seen = set()
    for name, cls in {**owners, "rod": Rod}.items():
        for f in fields(cls):
            marker = object()
            parts = split(**{f.name: marker})
            assert set(parts) == set(owners) | ({"rod"} if name == "rod" else set())
            owners_here = {**owners, "rod": Rod}
            assert getattr(parts[name], f.name) is marker, (name, f.name)
            for other, obj in parts.items():
                assert isinstance(obj, owners_here[other])
                if other != name:
                    assert obj == owners_here[other](), (f.name, other)
            assert f.name not in seen            # one owner per name
            seen.add(f.name)
    parts = split(steps=200, times=3, clamp_on=True, variant="global", solve32=False)
    assert parts["numerics"] == Numerics(steps=200) and parts["save"] == SaveAt(times=3)
    assert parts["physics"] == Physics(clamp_on=True) and parts["kernel"] == Kernel(variant="global", solve32=False)
    parts = split(steps=200, twist_bc="held", spin_drag=1e-2, run_fastest=True)
    assert parts["rod"] == Rod(twist_bc="held", spin_drag=1e-2) and parts["kernel"] == Kernel(run_fastest=True)


@pytest.mark.parametrize("key", ["n_times", "noise_seeds", "storage", "fused", "onchip_layout", "reuse_first",
                                 "factor_precision", "solve_precision", "device", "bu"])
def test_split_refuses_an_unknown_key_naming_it(key):
    """Old or misplaced keywords (the renamed n_times, the removed kernel options, simulate's own
    device, RunParams' fields) are a TypeError naming the key."""
    with pytest.raises(TypeError, match=f"unknown simulate option '{key}'"):
        split(steps=200, **{key: 1})


def _state(runs=1, n=6):
    return np.cumsum(np.full((runs, n), 1e-3), axis=1), np.zeros((runs, 2))


@pytest.mark.parametrize("call, name, cls", [
    (dict(params=10.0), "params", "RunParams"),
    (dict(params=(10.0, 0.0, 0.0, 0.5, 0.09)), "params", "RunParams"),
    (dict(numerics=SaveAt(times=3)), "numerics", "Numerics"),
    (dict(numerics={"steps": 200}), "numerics", "Numerics"),
    (dict(physics=Kernel()), "physics", "Physics"),
    (dict(save=3), "save", "SaveAt"),
    (dict(kernel="onchip"), "kernel", "Kernel"),
])
def test_simulate_refuses_a_wrong_options_type_naming_it(call, name, cls):
    """An option of the wrong type is a one-line SceneError naming the argument and the class it
    must be, before anything is compiled or allocated."""
    th, x1 = _state()
    kw = {"params": RunParams(10.0, t_final=0.09), **call}
    with pytest.raises(SceneError, match=rf"^simulate: {name} must be an options\.{cls}, got") as e:
        simulate(th, x1, kw.pop("params"), **kw, device="cpu")
    assert "\n" not in str(e.value)


def test_a_scene_file_with_retired_integrator_keys_loads_with_a_warning(tmp_path):
    """integrator.onchip_layout and integrator.solve_precision (read by older versions) are ignored
    with a RetiredKeyWarning naming the key; the scene is the one without them."""
    base = "[filament]\nn_segments = 6\n[drive]\nbu = 10.0\n[integrator]\nuniform_steps = 40\ngrowth_m = 8\n"
    (tmp_path / "new.toml").write_text(base)
    (tmp_path / "old.toml").write_text(base + 'onchip_layout = "lean-global-t"\n')
    (tmp_path / "both.toml").write_text(base + 'onchip_layout = "full"\nsolve_precision = "float32"\n')
    with pytest.warns(RetiredKeyWarning, match="integrator.onchip_layout") as rec:
        old = load_scene(tmp_path / "old.toml")
    assert len([w for w in rec if issubclass(w.category, RetiredKeyWarning)]) == 1
    new = load_scene(tmp_path / "new.toml")
    assert old == new and not hasattr(old, "onchip_layout") and not hasattr(old, "solve_precision")
    with pytest.warns(RetiredKeyWarning) as rec:
        both = load_scene(tmp_path / "both.toml")
    msgs = " ".join(str(w.message) for w in rec if issubclass(w.category, RetiredKeyWarning))
    assert "integrator.onchip_layout" in msgs and "integrator.solve_precision" in msgs and both == new
    with pytest.raises(SceneError, match="unknown key integrator.onchip_layouts"):   # not a retired key
        (tmp_path / "typo.toml").write_text(base + 'onchip_layouts = "full"\n')
        load_scene(tmp_path / "typo.toml")


OFF = switches(clamp_on=False, protocol="constant", forces=True, ends="driven", flow=None, kt=0.0, contact=None)


@pytest.mark.parametrize("device, n, precision, solver, on, expect", [
    ("cuda", 30, "float64", "chain", OFF, "onchip"),
    ("cuda", 100, "float64", "chain", OFF, "onchip"),
    ("cuda:0", 100, "float32", "chain", OFF, "onchip"),
    ("cuda", 200, "float64", "chain", OFF, "global"),
    ("cuda", 200, "float32", "chain", OFF, "global"),
    ("cpu", 30, "float64", "chain", OFF, "unfused"),
    ("cpu", 200, "float64", "chain", OFF, "unfused"),
    ("cuda", 30, "float64", "dense", OFF, "dense"),
    ("cpu", 30, "float64", "dense", OFF, "dense"),
    ("cuda", 30, "float64", "chain", {**OFF, "flow": True}, "unfused"),
    ("cuda", 30, "float64", "chain", {**OFF, "clamp": True, "protocol": True}, "onchip"),
])
def test_variants_choose_the_table(device, n, precision, solver, on, expect):
    """auto: on CUDA on chip where a block of ONCHIP_MIN_BLOCK runs fits (N <= 100), the global
    fused chain beyond; the CPU's separate passes; dense for the dense solver; separate passes
    where an effect the fused sweep does not take is on (flow)."""
    assert variants.choose("auto", device=device, n=n, precision=precision, solver=solver, on=on) == expect


def test_variants_choose_keeps_a_forced_variant_where_it_can_run():
    """A named variant runs as named (the on-chip kernel on the CPU device too), except that a
    batch the fused sweep cannot take gets separate passes and the dense solver dense."""
    for v in ("onchip", "global", "unfused"):
        for device in ("cpu", "cuda"):
            assert variants.choose(v, device=device, n=200, precision="float64", solver="chain", on=OFF) == v
            assert variants.choose(v, device=device, n=30, precision="float64", solver="chain",
                                   on={**OFF, "flow": True}) == "unfused"
            assert variants.choose(v, device=device, n=30, precision="float64", solver="dense", on=OFF) == "dense"
    assert variants.VARIANTS == ("auto", "onchip", "global", "unfused")


def test_simulate_reports_the_variant_that_ran():
    """info["variant"] on the CPU device: unfused by default, dense for the dense solver, the forced
    ones as named, unfused with the flow on."""
    th, x1 = _state()
    p = RunParams(10.0, t_final=0.09)
    kw = dict(numerics=Numerics(steps=20, growth_m=4), save=SaveAt(times=3), device="cpu")
    assert simulate(th, x1, p, **kw).info["variant"] == "unfused"
    assert simulate(th, x1, p, **{**kw, "numerics": Numerics(steps=20, growth_m=4, solver="dense")}
                    ).info["variant"] == "dense"
    for v in ("global", "unfused"):
        assert simulate(th, x1, p, kernel=Kernel(variant=v), **kw).info["variant"] == v
    with pytest.raises(SceneError, match="kernel.variant"):
        simulate(th, x1, p, kernel=Kernel(variant="shared"), **kw)


@pytest.mark.parametrize("times, precision", [(11, "float64"), (51, "float64"), (11, "mixed")])
def test_keep_final_brings_back_the_last_record_and_the_settle_state_bit_for_bit(times, precision):
    """SaveAt(keep="final"): the last record (q, forces, tau, t) and the settle state are those of
    keep="all" bit for bit (times = 11: the settle time 0.98 is no user record; 51: it is one; mixed:
    two precision phases); an unknown keep is refused naming the key."""
    th, x1 = _state()
    p = RunParams(10.0, t_final=0.09)
    kw = dict(numerics=Numerics(steps=50, growth_m=4, precision=precision), device="cpu")
    full = simulate(th, x1, p, save=SaveAt(times=times), **kw)
    last = simulate(th, x1, p, save=SaveAt(times=times, keep="final"), **kw)
    assert full.q.shape[1] == times and last.q.shape[1] == 1 and last.tau.tolist() == [1.0]
    for name in ("q", "forces", "t"):
        np.testing.assert_array_equal(getattr(last, name), getattr(full, name)[:, -1:], err_msg=name)
    np.testing.assert_array_equal(last.settle_q, full.settle_q)
    assert last.settle_tau == full.settle_tau
    with pytest.raises(SceneError, match="output.keep"):
        simulate(th, x1, p, save=SaveAt(times=times, keep="last"), **kw)


def test_uniform_steps_is_the_key_and_old_files_still_read(tmp_path):
    """integrator.uniform_steps names what the grid takes (uniform steps; the geometric start adds its
    own); an older file's integrator.steps is read as it with a warning, both at once is refused, and
    `run` prints the total the engine integrates."""
    import subprocess
    import sys
    import warnings

    from warp_filament.scene import RetiredKeyWarning, scene_from_dict

    new = scene_from_dict({"drive": {"bu": 10.0}, "integrator": {"uniform_steps": 400}})
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        old = scene_from_dict({"drive": {"bu": 10.0}, "integrator": {"steps": 400}})
    assert old == new and new.n_steps == 400
    assert any(issubclass(x.category, RetiredKeyWarning) and "uniform_steps" in str(x.message) for x in w)
    with pytest.raises(SceneError, match="same setting"):
        scene_from_dict({"drive": {"bu": 10.0}, "integrator": {"steps": 400, "uniform_steps": 400}})
    f = tmp_path / "s.toml"
    f.write_text('[drive]\nbu = 10.0\n[ensemble]\nruns = 2\n[integrator]\nuniform_steps = 400\n[output]\ntimes = 5\n')
    out = subprocess.run([sys.executable, "-m", "warp_filament.cli", "run", str(f), "--out", str(tmp_path / "s.h5"),
                          "--device", "cpu"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    import h5py
    with h5py.File(tmp_path / "s.h5") as h:
        total = len(h["grid"]) - 1
    assert f"2 runs x {total} steps (integrator.uniform_steps = 400" in out.stdout and total > 400
