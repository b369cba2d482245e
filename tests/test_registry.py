"""The effects registry drives the host layer and the kernels (issue 32: adding an effect means one term
module and one registry entry).

In this process: every entry's scene fields, TOML keys, Physics field, 3D refusal and build switch appear
where they should, by iteration.  In a subprocess (the classes are built from the registry when the
package is imported): a toy effect defined only by an ``Effect`` entry and a term module written to a
temporary folder gets a scene key, a Physics field, scene- and engine-side validation, a 3D refusal, a
docs/scenes.md line and a kernel term with a total force (the free-end rows); and an entry removed takes
its fields, keys, Physics field and build switch with it.
"""
import os
import subprocess
import sys
import textwrap
from dataclasses import fields
from pathlib import Path

import pytest

import warp_filament
from warp_filament import effects
from warp_filament.options import Physics
from warp_filament.scene import FIELD_TO_KEY, TOML_KEYS, Scene

ROOT = Path(warp_filament.__file__).resolve().parent.parent


def test_every_entry_reaches_scene_physics_and_toml():
    scene_fields = {f.name: f for f in fields(Scene)}
    physics_fields = {f.name: f for f in fields(Physics)}
    for e in effects.EFFECTS:
        for f in e.fields:
            table, key = f.toml.split(".")
            assert scene_fields[f.name].default == f.default and scene_fields[f.name].type == f.type
            assert TOML_KEYS[table][key] == f.name and FIELD_TO_KEY[f.name] == f.toml
        for name in e.props:
            assert isinstance(getattr(Scene, name), property)
        if e.param is not None:
            assert physics_fields[e.param.name].default == e.param.default
    # the effects' own fields sit together, in registry order, after drive.ends (the layout of stores)
    own = [f.name for f in effects.scene_fields()]
    names = list(scene_fields)
    start = names.index("ends") + 1
    assert names[start:start + len(own)] == own
    assert list(physics_fields)[4:] == [p.name for p in effects.params()]
    assert list(effects.build_switches()) == [e.switch for e in effects.EFFECTS]
    with pytest.raises(TypeError, match="unknown effect switch"):
        effects.build_switches(gravity=True)


def test_scene_to_engine_mapping_comes_from_the_params():
    from warp_filament.api import simulate_kwargs

    s = Scene(bu=20.0, body_fy=-3.0, shear=1.0)
    kw = simulate_kwargs(s, first_step=None)
    for p in effects.params():
        assert kw[p.name] == p.from_scene(s)
    assert kw["body_force"] == (0.0, -3.0) and kw["flow"] == ((0.0, 1.0), (0.0, -0.0)) and kw["kt"] == 0.0


def test_3d_refusals_come_from_the_registry():
    from warp_filament.validate import SceneError

    for e in effects.EFFECTS:
        if e.three_d and e.name == "body force":
            with pytest.raises(SceneError, match=r"\[body_force\] is not available with filament.dimension = 3 "
                                                 r"\(no body force in 3D\)"):
                Scene(bu=1.0, dimension=3, body_fy=1.0)


# the toy term: a downward weight g per unit length, Q_k = -h^2 (N - k - 1/2) cos(theta_k) g (the body
# force's y part); g sits in Effects.cpar[4] as -g, a slot past the others' (effects.pack pads them)
TOY_TERM = '''
from types import SimpleNamespace

import warp as wp


def make_toy_weight(ctx):
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD = ctx.module

    @wp.func(module=MOD, inline=True)
    def toy_residual(xi: S, k: int, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                     ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        arm = h * h * (S(n - k) - half)
        return xi + arm * (cs[k, r] * cpar[4])

    @wp.func(module=MOD)
    def toy_jacobian(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                     cpar: wp.array(dtype=S), jac: wp.array3d(dtype=S), r: int):
        for k in range(n):
            arm = h * h * (S(n - k) - half)
            jac[k, k, r] = jac[k, k, r] + arm * (sn[k, r] * cpar[4])

    @wp.func(module=MOD, inline=True)
    def toy_total(cpar: wp.array(dtype=S)):
        return V2(zero, cpar[4])

    return SimpleNamespace(name="toy_weight", residual=toy_residual, jacobian=toy_jacobian, total=toy_total,
                           in_rates=True)
'''

# load the registry before the package, change it, then import the package (which builds Scene,
# Physics, TOML_KEYS and the docs table from it)
PRELUDE = '''
import importlib.util, sys
import numpy as np
spec = importlib.util.spec_from_file_location("warp_filament.effects", {effects_py!r})
fx = importlib.util.module_from_spec(spec)
sys.modules["warp_filament.effects"] = fx
spec.loader.exec_module(fx)
'''

TOY = PRELUDE + '''
def check_weight(value, n):            # the engine-side check (no package import before the entry is in)
    from warp_filament.validate import number
    return None if value is None else number("weight.g", value, lo=0.0)


TOY = fx.Effect(
    "toy weight", "[weight] g", "toy", "a downward weight g per unit length", "tests/test_registry.py",
    on=lambda kw: kw.get("weight") is not None, scene_on=lambda s: s.weight_g is not None,
    key=lambda scene=None: "weight.g", term="toyfx.toy_weight", role="force", fusable=False,
    fields=(fx.SceneField("weight_g", "weight.g", lo=0.0, doc=("E_b / L^3", ">= 0", "off", "downward weight")),),
    param=fx.Param("weight", doc="``weight`` g (E_b / L^3)", from_scene=lambda s: s.weight_g,
                   check=check_weight),
    three_d="no weight in 3D",
    pack=lambda kw: {"cpar": np.zeros(5) if kw.get("weight") is None else np.array([0.0, 0.0, 0.0, 0.0, -kw["weight"]])})
fx.EFFECTS = fx.EFFECTS + (TOY,)

import warnings
from dataclasses import fields
import warp as wp
wp.config.quiet = True
from warp_filament import kernels as K
from warp_filament.api import run
from warp_filament.effects import enabled
from warp_filament.engine import simulate
from warp_filament.options import Physics, RunParams, SaveAt
from warp_filament.scene import TOML_KEYS, Scene, scene_from_dict
from warp_filament.scene_doc import render
from warp_filament.validate import SceneError

assert "weight_g" in [f.name for f in fields(Scene)] and TOML_KEYS["weight"] == {"g": "weight_g"}
assert "weight" in [f.name for f in fields(Physics)] and Physics().weight is None
assert "| `weight.g` | number | off | E_b / L^3 | >= 0 | downward weight |" in render()
for bad, where in ((lambda: scene_from_dict({"drive": {"bu": 20.0}, "weight": {"g": -1.0}}), "scene"),
                   (lambda: Scene(bu=1.0, dimension=3, weight_g=1.0), "3D"),
                   (lambda: simulate(np.full((1, 10), 1e-3), np.zeros((1, 2)), RunParams(bu=20.0),
                                     physics=Physics(weight=-1.0), device="cpu"), "engine")):
    try:
        bad()
        raise AssertionError(where + " accepted")
    except SceneError as e:
        print(where, "refused:", e)
base = dict(n_segments=10, runs=2, steps=200, growth_m=8, output_times=5, noise_variance=1e-6)
for extra in ({"bu": 20.0}, {"bu": 20.0, "solver": "dense"}, {"bu": 0.0, "ends": "free", "t_final": 0.05}):
    toy = Scene(**base, **extra, weight_g=5.0)
    assert "toy weight" in enabled(toy)
    a = run(toy, device="cpu", classify=False)
    b = run(Scene(**base, **extra, body_fy=-5.0), device="cpu", classify=False)
    c = run(Scene(**base, **extra), device="cpu", classify=False)
    for name in ("q", "forces", "status", "newton_max"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.allclose(a.q, c.q)
    print(extra, "toy == body force (0, -5)")
assert K.build(10, toy=True).advance is not K.build(10).advance      # the builder takes the new switch
print("OK")
'''

REMOVED = PRELUDE + '''
fx.EFFECTS = tuple(e for e in fx.EFFECTS if e.name != "body force")
from dataclasses import fields
from warp_filament import kernels as K
from warp_filament.options import Physics
from warp_filament.scene import TOML_KEYS, Scene, scene_from_dict
from warp_filament.scene_doc import KEYS
from warp_filament.validate import SceneError
assert not {"body_fx", "body_fy"} & {f.name for f in fields(Scene)}
assert "body_force" not in {f.name for f in fields(Physics)} and "body_force" not in TOML_KEYS
assert not hasattr(Scene, "body_force") and "body_force.fx" not in KEYS
try:
    scene_from_dict({"drive": {"bu": 1.0}, "body_force": {"fy": 1.0}})
    raise AssertionError("accepted")
except SceneError as e:
    assert "unknown table [body_force]" in str(e), e
try:
    K.build(10, body=True)
    raise AssertionError("accepted")
except TypeError as e:
    assert "unknown effect switch(es) 'body'" in str(e), e
print("OK")
'''


def _run(script: str, tmp_path: Path) -> str:
    """Run a script with tmp_path (the toy term's package) and this checkout first on the path."""
    rest = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)] + rest))
    code = script.replace("{effects_py!r}", repr(str(Path(effects.__file__).resolve())))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                       timeout=600)
    assert p.returncode == 0 and p.stdout.strip().endswith("OK"), p.stdout + p.stderr
    return p.stdout


def test_a_toy_effect_is_one_entry_and_one_term_module(tmp_path):
    """Scene key, Physics field, scene / engine / 3D validation, docs line and kernel term (the free-end
    rows take its total force) of an effect that no package file names: the weight g gives exactly the
    body force (0, -g)'s results, driven (chain and dense) and free."""
    (tmp_path / "toyfx").mkdir()
    (tmp_path / "toyfx" / "__init__.py").write_text("")
    (tmp_path / "toyfx" / "toy_weight.py").write_text(textwrap.dedent(TOY_TERM))
    out = _run(TOY, tmp_path)
    assert "scene refused: weight.g must be >= 0" in out
    assert "3D refused: [weight] is not available with filament.dimension = 3 (no weight in 3D)" in out
    assert "engine refused: weight.g must be >= 0" in out
    assert out.count("toy == body force") == 3


def test_removing_an_entry_removes_its_fields_keys_and_switch(tmp_path):
    _run(REMOVED, tmp_path)


def test_pack_fills_each_effects_slots():
    import numpy as np

    out = effects.pack(contact=(0.01, 2.0), body_force=(1.0, -3.0), kt=0.5)
    np.testing.assert_array_equal(out["cpar"], [0.01, 2.0, 1.0, -3.0])
    assert out["kt"] == 0.5 and np.all(out["flw"] == 0.0)
