"""``--set key=value``: changes the stored scene (run) and the sweep definition (sweep), validated
exactly like the file: a bad key or value is one line on stderr, exit 2, nothing written."""
import json

import h5py
import pytest

from warp_filament.cli import main
from warp_filament.overrides import apply, parse_item
from warp_filament.scene import SceneError
from conftest import TOY_SCENE

SCENE = TOY_SCENE
SWEEP = SCENE + "[sweep]\nruns_per_point = 2\n[sweep.axes]\nbu = [5.0, 50.0]\n"


def test_values_are_toml_values():
    assert parse_item("drive.bu=300") == (["drive", "bu"], 300)
    assert parse_item("initial.noise_variance=1e-10") == (["initial", "noise_variance"], 1e-10)
    assert parse_item("integrator.scheme=bdf2") == (["integrator", "scheme"], "bdf2")
    assert parse_item('integrator.scheme="bdf2"') == (["integrator", "scheme"], "bdf2")
    assert parse_item("sweep.axes.bu={log = [1, 1e3, 4]}")[1] == {"log": [1, 1e3, 4]}
    assert apply({"drive": {"bu": 1.0}}, ["drive.bu=2", "clamp.c=5", "drive.bu=3"]) == \
        {"drive": {"bu": 3}, "clamp": {"c": 5}}
    for bad in ("bu=3", "drive.bu", ".bu=3", "drive.bu=[1,"):
        with pytest.raises(SceneError):
            parse_item(bad)
    with pytest.raises(SceneError, match="is a value, not a table"):
        apply({"drive": {"bu": 1.0}}, ["drive.bu.x=1"])


def test_set_changes_the_stored_scene(tmp_path):
    (tmp_path / "s.toml").write_text(SCENE)
    out = tmp_path / "r.h5"
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(out), "--device", "cpu", "--allow-flagged",
                 "--set", "drive.bu=300", "--set", "ensemble.runs=3", "--set", "integrator.scheme=bdf2"]) == 0
    with h5py.File(out) as f:
        sc = f["scene"].attrs
        assert (sc["bu"], sc["runs"], sc["scheme"]) == (300.0, 3, "bdf2")
        assert json.loads(f.attrs["scene_json"])["bu"] == 300.0
        assert f["class"].shape == (3,)
        assert json.loads(f.attrs["overrides"]) == ["drive.bu=300", "ensemble.runs=3", "integrator.scheme=bdf2"]


def test_set_changes_the_sweep(tmp_path):
    (tmp_path / "w.toml").write_text(SWEEP)
    out = tmp_path / "sw"
    assert main(["sweep", str(tmp_path / "w.toml"), "--out", str(out), "--device", "cpu", "--allow-flagged",
                 "--set", "sweep.runs_per_point=3", "--set", "sweep.axes.bu=[7.0]", "--set", "drive.a=0.5"]) == 0
    with h5py.File(out / "sweep.h5") as f:
        assert f["class"].shape == (1, 3) and f["points"][()].tolist() == [[7.0]]
        d = json.loads(f.attrs["definition"])
        assert d["sweep"]["runs_per_point"] == 3 and d["scene"]["drive"]["a"] == 0.5
        assert json.loads(f.attrs["scene_json"])["a"] == 0.5


@pytest.mark.parametrize("cmd, item, words", [
    ("run", "drive.bux=3", "drive.bux"),
    ("run", "drive.bu=-1", "drive.bu"),
    ("run", "sweep.runs_per_point=16", "[sweep]"),
    ("run", "bu=3", "--set bu=3"),
    ("sweep", "sweep.runs_per_pont=4", "sweep.runs_per_pont"),
    ("sweep", "sweep.axes.bu=[]", "sweep.axes.bu"),
    ("map", "map.p_min=0.9", "map.p_min"),
])
def test_bad_set_is_one_line_exit_2(tmp_path, capsys, cmd, item, words):
    (tmp_path / "f.toml").write_text(
        {"run": SCENE, "sweep": SWEEP,
         "map": SCENE + "[map]\nbu = [5.0, 50.0]\nstart_points = 2\nruns_per_point = 2\nmax_points = 2\n"}[cmd])
    out = tmp_path / ("r.h5" if cmd == "run" else "o")
    assert main([cmd, str(tmp_path / "f.toml"), "--out", str(out), "--device", "cpu", "--set", item]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("warp-filament: error:") and words in err
    assert not out.exists()
