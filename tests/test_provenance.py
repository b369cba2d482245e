"""Every store (run, rerun, merged sweep) carries the provenance attributes of ``provenance``, and
they are right: version, git commit and dirty flag, UTC time, command line, host, device, Warp."""
import datetime
import json
import shlex
import socket
import subprocess
import tomllib
from pathlib import Path

import h5py
import pytest
import warp as wp

import warp_filament
from warp_filament import provenance
from warp_filament.cli import main
from conftest import TOY_SCENE

ROOT = Path(warp_filament.__file__).resolve().parent.parent
SCENE = TOY_SCENE


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """{kind: (store path, argv)} of a run, a rerun and a sweep made through the CLI on the CPU."""
    d = tmp_path_factory.mktemp("prov")
    (d / "scene.toml").write_text(SCENE)
    (d / "sweep.toml").write_text(SCENE + "[sweep]\nruns_per_point = 2\n[sweep.axes]\nbu = [5.0, 50.0]\n")
    made = {"run": (d / "run.h5", ["run", str(d / "scene.toml"), "--out", str(d / "run.h5"), "--device", "cpu",
                                   "--allow-flagged"]),
            "rerun": (d / "again.h5", ["rerun", str(d / "run.h5"), "--out", str(d / "again.h5"), "--device", "cpu"]),
            "sweep": (d / "sw" / "sweep.h5", ["sweep", str(d / "sweep.toml"), "--out", str(d / "sw"),
                                              "--device", "cpu", "--allow-flagged"])}
    for _, argv in made.values():
        assert main(argv) == 0
    return made


@pytest.mark.parametrize("kind", ["run", "rerun", "sweep"])
def test_provenance_attributes_exist_and_are_right(stores, kind):
    path, argv = stores[kind]
    with h5py.File(path) as f:
        a = dict(f.attrs)
    assert a["warp_filament_version"] == provenance.package_version() == warp_filament.__version__
    made = datetime.datetime.fromisoformat(a["created_utc"])
    assert made.utcoffset() == datetime.timedelta(0)
    assert abs((datetime.datetime.now(datetime.timezone.utc) - made).total_seconds()) < 600
    assert shlex.split(a["command_line"]) == ["warp-filament", *argv]
    assert a["host"] == socket.gethostname()
    assert json.loads(a["device_name"]) == {"cpu": provenance.cpu_name()}
    assert a["warp_version"] == wp.config.version
    toolkit = wp.get_cuda_toolkit_version()
    assert a.get("cuda_toolkit_version") == (".".join(map(str, toolkit)) if toolkit else None)
    assert ("cuda_driver_version" in a) == wp.is_cuda_available()
    if (ROOT / ".git").exists():
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
        assert a["git_commit"] == head.stdout.strip() and len(a["git_commit"]) == 40
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True).stdout.strip()
        assert a["git_dirty"] == int(bool(dirty))
    else:
        assert "git_commit" not in a and "git_dirty" not in a


def test_version_agrees_with_pyproject():
    pyproject = ROOT / "pyproject.toml"
    if not pyproject.exists():
        pytest.skip("not a checkout")
    assert tomllib.loads(pyproject.read_text())["project"]["version"] == warp_filament.__version__


def test_git_state_absent_outside_a_checkout_and_dirty_flag(tmp_path, monkeypatch):
    monkeypatch.setattr(provenance, "PACKAGE_DIR", tmp_path / "warp_filament")
    assert provenance.git_state() == {}
    repo = tmp_path
    for cmd in (["init", "-q"], ["config", "user.email", "a@b"], ["config", "user.name", "a"]):
        subprocess.run(["git", "-C", str(repo), *cmd], check=True)
    (repo / "x.txt").write_text("1")
    subprocess.run(["git", "-C", str(repo), "add", "x.txt"], check=True)
    subprocess.run(["git", "-C", str(repo), "commit", "-qm", "x"], check=True)
    clean = provenance.git_state()
    assert clean["git_dirty"] == 0 and len(clean["git_commit"]) == 40
    (repo / "x.txt").write_text("2")
    assert provenance.git_state() == {**clean, "git_dirty": 1}


class _Dist:
    def __init__(self, url):
        self.url = url

    def read_text(self, name):
        return json.dumps({"dir_info": {"editable": True}, "url": self.url})


def test_metadata_version_only_when_it_is_of_this_code():
    assert provenance._this_tree(_Dist(f"file://{provenance.PACKAGE_DIR.parent}"))
    assert not provenance._this_tree(_Dist("file:///somewhere/else"))
