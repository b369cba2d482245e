"""Quiet by default: no Warp banner or "Module ... load" line on the stdout of a command, no CUDA
warning on stderr of a machine without a CUDA driver; ``-v`` shows them."""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import warp as wp

import warp_filament
from conftest import TOY_SCENE

ROOT = Path(warp_filament.__file__).resolve().parent.parent
SCENE = TOY_SCENE


def cli(*args, cwd):
    """(rc, stdout, stderr) of ``warp-filament ARGS`` in a fresh process using this tree."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", *args], capture_output=True, text=True,
                       cwd=cwd, env=env, timeout=600)
    return p.returncode, p.stdout, p.stderr


def warp_lines(text):
    return [ln for ln in text.splitlines() if ln.startswith("Module ") or ln.startswith("Warp ")
            or "Kernel cache" in ln]


@pytest.mark.parametrize("cmd", ["run", "summary"])
def test_stdout_holds_no_warp_lines(tmp_path, cmd):
    (tmp_path / "s.toml").write_text(SCENE)
    rc, out, err = cli("run", "s.toml", "--out", "r.h5", "--device", "cpu", "--allow-flagged", cwd=tmp_path)
    assert rc == 0, err
    if cmd == "summary":
        rc, out, err = cli("summary", "r.h5", cwd=tmp_path)
        assert rc == 0, err
    assert "runs" in out and warp_lines(out) == []
    if not wp.is_cuda_available():
        assert "CUDA" not in err


def test_verbose_shows_module_lines(tmp_path):
    (tmp_path / "s.toml").write_text(SCENE)
    rc, out, err = cli("run", "s.toml", "--out", "r.h5", "--device", "cpu", "--allow-flagged", "-v", cwd=tmp_path)
    assert rc == 0, err
    assert any(ln.startswith("Module ") for ln in out.splitlines())
    assert any(ln.startswith("Warp ") for ln in out.splitlines())
