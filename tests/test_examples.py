"""Every script of examples/ runs at toy size on the CPU device and writes what it promises."""
import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

import warp_filament

ROOT = Path(warp_filament.__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def example(name, *args, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                       cwd=cwd, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    return p.stdout


@pytest.fixture(scope="module")
def sweep_out(tmp_path_factory):
    d = tmp_path_factory.mktemp("ex")
    return d, example("shape_statistics.py", "--toy", "--out", str(d / "stats"), "--device", "cpu", cwd=d)


def test_examples_folder_holds_the_tested_scripts():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == ["read_store.py", "shape_statistics.py",
                                                             "single_run_movie.py"]


def test_shape_statistics(sweep_out):
    d, out = sweep_out
    assert "Wilson" in out and (d / "stats" / "sweep.h5").is_file()
    assert (d / "stats" / "summary.csv").read_text().startswith("bu,runs,flip,")
    assert (d / "stats" / "classes.png").stat().st_size > 5000


def test_single_run_movie(tmp_path):
    from PIL import Image

    example("single_run_movie.py", "--toy", "--out", str(tmp_path / "one"), "--device", "cpu", cwd=tmp_path)
    with h5py.File(tmp_path / "one" / "run.h5") as f:
        records = f["tau"].shape[0]
    with Image.open(tmp_path / "one" / "movie.gif") as im:
        assert im.n_frames == records
    assert (tmp_path / "one" / "forces.png").stat().st_size > 5000


def test_read_store(sweep_out):
    d, _ = sweep_out
    out = example("read_store.py", str(d / "stats" / "sweep.h5"), cwd=d)
    assert "unsettled" in out and "warp_filament_version" in out and "('point', 'run', 'tau', 'component')" in out
