"""Robustness, second pass (issue 37): concurrent writers, batch files that lie, what --overwrite may
replace, rerun onto its input, SIGTERM / SIGHUP, environment failures and numbers at the edge.
CPU device; the subprocess tests run the CLI as a user would."""
import contextlib
import errno
import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from warp_filament import atomic, store
from warp_filament.cli import main

ROOT = Path(__file__).resolve().parents[1]
ROUNDS = int(os.environ.get("WARP_FILAMENT_RACE_ROUNDS", "1"))      # races of two processes per test
COUNTS: dict = {}
CLASSES = {   # test -> the row of docs/stability.md ("Bad input and faults") it counts in
    "test_two_runs_racing_on_one_out_leave_one_store_and_one_message": "concurrent writers",
    "test_two_sweeps_racing_on_one_folder_end_with_the_reference_store": "concurrent writers",
    "test_no_clobber_rename_keeps_a_file_written_meanwhile": "concurrent writers",
    "test_temporary_names_are_unique_and_only_stale_ones_are_cleaned": "concurrent writers",
    "test_a_second_sweep_keeps_a_live_batch_partial_file": "concurrent writers",
    "test_map_json_and_plots_are_written_atomically": "concurrent writers",
    "test_a_foreign_batch_file_under_another_name_is_recomputed": "batch files that lie",
    "test_a_stripped_and_edited_batch_file_is_not_trusted": "batch files that lie",
    "test_check_refuses_a_batch_of_another_sweep_as_the_real_command_does": "batch files that lie",
    "test_map_check_refuses_a_first_round_of_another_definition": "batch files that lie",
    "test_overwrite_refuses_devices_fifos_and_other_files": "what --overwrite may replace",
    "test_overwrite_replaces_a_store_even_a_truncated_one": "what --overwrite may replace",
    "test_out_with_a_trailing_slash_names_a_folder": "what --overwrite may replace",
    "test_rerun_refuses_its_input_as_output": "rerun verdicts",
    "test_rerun_reads_its_input_once_and_stores_its_initial_states": "rerun verdicts",
    "test_sigterm_mid_run_and_sighup_mid_write": "SIGTERM / SIGHUP",
    "test_sigterm_mid_sweep_then_resume_bit_for_bit": "SIGTERM / SIGHUP",
    "test_a_failing_environment_is_exit_74_not_bad_input": "environment failures (exit 74)",
    "test_permission_lost_at_the_rename_and_a_full_disk_mid_sweep": "environment failures (exit 74)",
    "test_a_toml_date_in_a_map_file_is_one_line": "smaller cases",
    "test_bench_counts_out_of_range_are_one_line": "smaller cases",
    "test_device_and_progress_arguments_are_checked_in_the_api": "smaller cases",
    "test_plot_errors_name_the_path": "smaller cases",
    "test_the_first_step_floor_keeps_the_scheme_tables_finite": "numbers at the edge",
    "test_tiny_noise_or_first_step_is_refused_naming_the_field": "numbers at the edge",
}
SCENE = ("[filament]\nn_segments = 6\n[drive]\nbu = 50.0\n[ensemble]\nruns = 6\n[initial]\nseed = 3\n"
         "[integrator]\nuniform_steps = 200\ngrowth_m = 8\n[output]\ntimes = 5\n")
SWEEP = SCENE.replace("[ensemble]\nruns = 6\n", "") + \
    "[sweep]\nruns_per_point = 3\nbatch_runs = 2\n[sweep.axes]\nbu = [40.0, 50.0, 60.0]\n"   # 5 batches


def cmd(*args):
    return [sys.executable, "-m", "warp_filament.cli", *map(str, args), "--device", "cpu"]


def env():
    e = {**os.environ, "PYTHONPATH": str(ROOT)}
    e.pop("WARP_FILAMENT_FAULT", None)
    return e


def quiet_main(*args, device=True):
    with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.redirect_stderr(io.StringIO()) as err:
        rc = main([*map(str, args), *(["--device", "cpu"] if device else [])])
    return rc, err.getvalue(), out.getvalue()


def partials(folder):
    return sorted(Path(folder).rglob("*.partial"))


def error_lines(text):
    return [ln for ln in text.splitlines() if ln.startswith("warp-filament: error:")]


@pytest.fixture(autouse=True)
def counted(request):
    """Count each passing test (one case per parametrization) in its row of docs/stability.md."""
    yield
    row = CLASSES.get(request.node.originalname)
    if row is not None:
        COUNTS.setdefault(row, {"tried": 0, "violations": 0})["tried"] += 1


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("robust")
    (d / "s.toml").write_text(SCENE)
    (d / "w.toml").write_text(SWEEP)
    assert quiet_main("run", d / "s.toml", "--out", d / "ref.h5", "--allow-flagged")[0] == 0
    assert quiet_main("sweep", d / "w.toml", "--out", d / "ref")[0] == 0
    return d


def dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


# ------------------------------------------------------------------ 1. concurrent writers

@pytest.mark.parametrize("k", range(ROUNDS))
def test_two_runs_racing_on_one_out_leave_one_store_and_one_message(files, tmp_path, k):
    out = tmp_path / "race.h5"
    procs = [subprocess.Popen(cmd("run", files / "s.toml", "--out", out, "--allow-flagged"), env=env(),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    res = [(p.wait(), p.stderr.read()) for p in procs]
    codes = sorted(r[0] for r in res)
    assert codes == [0, 2], res
    loser = next(err for rc, err in res if rc == 2)
    assert len(error_lines(loser)) == 1 and ("exists" in loser or "another process" in loser), loser
    assert store.verify(out) is None
    assert store.compare(out, files / "ref.h5") == []
    assert partials(tmp_path) == []


def test_two_sweeps_racing_on_one_folder_end_with_the_reference_store(files, tmp_path):
    out = tmp_path / "sw"
    procs = [subprocess.Popen(cmd("sweep", files / "w.toml", "--out", out), env=env(), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    res = [(p.wait(), p.stderr.read()) for p in procs]
    assert [r[0] for r in res] == [0, 0], res
    assert store.verify(out / "sweep.h5") is None
    assert store.compare(out / "sweep.h5", files / "ref" / "sweep.h5") == []
    assert partials(out) == []


def test_no_clobber_rename_keeps_a_file_written_meanwhile(tmp_path):
    final = tmp_path / "x.h5"
    with pytest.raises(FileExistsError, match="another process"):
        with atomic.writing(final, no_clobber=True) as tmp:
            Path(tmp).write_bytes(b"mine")
            final.write_bytes(b"theirs")                 # another process got there first
    assert final.read_bytes() == b"theirs"
    assert partials(tmp_path) == []


def test_temporary_names_are_unique_and_only_stale_ones_are_cleaned(tmp_path):
    a, b = atomic.temp_name(tmp_path / "f.h5"), atomic.temp_name(tmp_path / "f.h5")
    assert a != b and atomic.owner(a)[1] == os.getpid()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        host = atomic._host()
        live = tmp_path / f"f.h5.wf-{sleeper.pid}-0000abcd-{host}.partial"
        dead = tmp_path / f"f.h5.wf-{dead_pid()}-0000abce-{host}.partial"
        other_new = tmp_path / "f.h5.wf-12-0000abcf-elsewhere.partial"
        other_old = tmp_path / "f.h5.wf-13-0000abd0-elsewhere.partial"
        legacy_old = tmp_path / "f.h5.partial"
        for p in (live, dead, other_new, other_old, legacy_old):
            p.write_bytes(b"x")
        old = time.time() - 2 * atomic.STALE_AGE_S
        os.utime(other_old, (old, old))
        os.utime(legacy_old, (old, old))
        gone = atomic.clean_stale(tmp_path, "f.h5.")
        assert sorted(gone) == sorted([dead, other_old, legacy_old])
        assert live.exists() and other_new.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_second_sweep_keeps_a_live_batch_partial_file(files, tmp_path):
    out = tmp_path / "sw"
    (out / "batches").mkdir(parents=True)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        host = atomic._host()
        live = out / "batches" / f"batch_00002.h5.wf-{sleeper.pid}-00000001-{host}.partial"
        dead = out / "batches" / f"batch_00003.h5.wf-{dead_pid()}-00000002-{host}.partial"
        live.write_bytes(b"being written")
        dead.write_bytes(b"left by a killed sweep")
        rc, err, _ = quiet_main("sweep", files / "w.toml", "--out", out)
        assert rc == 0, err
        assert live.exists() and live.read_bytes() == b"being written"
        assert not dead.exists()
        assert store.compare(out / "sweep.h5", files / "ref" / "sweep.h5") == []
    finally:
        sleeper.kill()
        sleeper.wait()


def test_map_json_and_plots_are_written_atomically(files, tmp_path, monkeypatch):
    from warp_filament import mapping

    calls = []
    real = atomic.replace
    monkeypatch.setattr(atomic, "replace", lambda tmp, final, **kw: calls.append(Path(final).name) or
                        real(tmp, final, **kw))
    spec = mapping.MapSpec(scene={}, bu_lo=1.0, bu_hi=10.0, start_points=2, max_points=2)
    mapping.run_map(spec, tmp_path / "m", evaluate=lambda bus, rnd: {b: np.array([1.0, 0, 0, 0]) for b in bus},
                    stream=io.StringIO())
    rc, err, _ = quiet_main("plot", "shapes", files / "ref.h5", "--out", tmp_path / "s.png", device=False)
    assert rc == 0, err
    assert calls == ["map.json", "s.png"]
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"
    assert partials(tmp_path) == []


# ------------------------------------------------------------------ 2. batch files prove what they hold

def sweep_copy(files, tmp_path, name="copy"):
    import shutil

    out = tmp_path / name
    shutil.copytree(files / "ref", out)
    (out / "sweep.h5").unlink()
    return out


def test_a_foreign_batch_file_under_another_name_is_recomputed(files, tmp_path):
    import shutil

    out = sweep_copy(files, tmp_path)
    shutil.copyfile(out / "batches" / "batch_00001.h5", out / "batches" / "batch_00003.h5")
    rc, err, _ = quiet_main("sweep", files / "w.toml", "--out", out)
    assert rc == 0, err
    assert "batch_00003.h5: damaged (does not prove it is this batch" in err, err
    assert "batch_00001.h5: damaged" not in err
    assert store.compare(out / "sweep.h5", files / "ref" / "sweep.h5") == []
    with h5py.File(out / "sweep.h5", "r") as h:
        assert not np.any(h["status"][()] == -1)          # no run left unfilled


def test_a_stripped_and_edited_batch_file_is_not_trusted(files, tmp_path):
    out = sweep_copy(files, tmp_path)
    with h5py.File(out / "batches" / "batch_00002.h5", "r+") as h:
        for ds in ("q", "status"):
            del h[ds].attrs["sha256"]
        h["q"][0, -1, 3] += 1.0
        h["status"][0] = 0
    with h5py.File(out / "batches" / "batch_00004.h5", "r+") as h:     # an earlier version: no proof
        for k in ("batch", "pair_start", "pair_stop"):
            del h.attrs[k]
    rc, err, _ = quiet_main("sweep", files / "w.toml", "--out", out)
    assert rc == 0, err
    assert "batch_00002.h5: damaged (/q has no checksum" in err, err
    assert "batch_00004.h5: damaged (does not prove" in err, err
    assert store.compare(out / "sweep.h5", files / "ref" / "sweep.h5") == []


def test_check_refuses_a_batch_of_another_sweep_as_the_real_command_does(files, tmp_path):
    import shutil

    out = sweep_copy(files, tmp_path)
    other = tmp_path / "other.toml"
    other.write_text(SWEEP.replace("bu = [40.0, 50.0, 60.0]", "bu = [41.0, 50.0, 60.0]"))
    assert quiet_main("sweep", other, "--out", tmp_path / "o")[0] == 0
    shutil.copyfile(tmp_path / "o" / "batches" / "batch_00000.h5", out / "batches" / "batch_00000.h5")
    before = sorted(p.name for p in out.rglob("*"))
    answers = [quiet_main("sweep", files / "w.toml", "--out", out, *extra) for extra in (["--check"], [])]
    for rc, err, _ in answers:
        assert rc == 2 and len(error_lines(err)) == 1 and "different sweep definition" in err, err
    assert error_lines(answers[0][1]) == error_lines(answers[1][1])
    assert sorted(p.name for p in out.rglob("*")) == before


def test_map_check_refuses_a_first_round_of_another_definition(files, tmp_path):
    import shutil

    mp = tmp_path / "m.toml"
    mp.write_text(SCENE.replace("[ensemble]\nruns = 6\n", "") +
                  "[map]\nbu = [40.0, 60.0]\nstart_points = 2\nruns_per_point = 2\nmax_points = 2\nbatch_runs = 4\n")
    (tmp_path / "m" / "round_00" / "batches").mkdir(parents=True)
    shutil.copyfile(files / "ref" / "batches" / "batch_00000.h5",
                    tmp_path / "m" / "round_00" / "batches" / "batch_00000.h5")
    for extra in (["--check"], []):
        rc, err, _ = quiet_main("map", mp, "--out", tmp_path / "m", *extra)
        assert rc == 2 and len(error_lines(err)) == 1 and "different sweep definition" in err, (extra, err)
    assert not (tmp_path / "m" / "map.json").exists()


# ------------------------------------------------------------------ 3. what --overwrite may replace

def test_overwrite_refuses_devices_fifos_and_other_files(files, tmp_path):
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    text = tmp_path / "notes.h5"
    text.write_text("my notes, not a store\n")
    for out, words in ((fifo, "is a FIFO"), (text, "is not an HDF5 store")):
        for extra in (["--check"], []):
            rc, err, _ = quiet_main("run", files / "s.toml", "--out", out, "--overwrite", *extra)
            assert rc == 2 and len(error_lines(err)) == 1 and words in err and str(out) in err, err
    assert text.read_text() == "my notes, not a store\n" and fifo.is_fifo()
    png = tmp_path / "p.png"
    png.write_text("not an image")
    rc, err, _ = quiet_main("plot", "shapes", files / "ref.h5", "--out", png, device=False)
    assert rc == 2 and "is not a PNG image" in err and png.read_text() == "not an image", err
    (tmp_path / "sw").mkdir()
    os.mkfifo(tmp_path / "sw" / "sweep.h5")
    rc, err, _ = quiet_main("sweep", files / "w.toml", "--out", tmp_path / "sw", "--check")
    assert rc == 2 and "sweep.h5 is a FIFO" in err, err
    mp = tmp_path / "sw" / "m.toml"
    mp.write_text(SCENE.replace("[ensemble]\nruns = 6\n", "") + "[map]\nbu = [40.0, 60.0]\nstart_points = 2\n")
    (tmp_path / "sw" / "map.json").unlink(missing_ok=True)
    (tmp_path / "sw" / "map.json").write_text("\x00binary")
    rc, err, _ = quiet_main("map", mp, "--out", tmp_path / "sw", "--check")
    assert rc == 2 and "map.json exists and is not a JSON file" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.h5", "p.png", "pipe.h5", "sw"]


def test_overwrite_replaces_a_store_even_a_truncated_one(files, tmp_path):
    out = tmp_path / "x.h5"
    out.write_bytes((files / "ref.h5").read_bytes()[:5])          # a prefix of the HDF5 signature
    assert quiet_main("run", files / "s.toml", "--out", out, "--overwrite", "--allow-flagged")[0] == 0
    assert store.compare(out, files / "ref.h5") == []
    rc, err, _ = quiet_main("plot", "shapes", out, "--out", tmp_path / "a.png", device=False)
    assert rc == 0 and quiet_main("plot", "shapes", out, "--out", tmp_path / "a.png", device=False)[0] == 0


def test_out_with_a_trailing_slash_names_a_folder(files, tmp_path):
    rc, err, _ = quiet_main("run", files / "s.toml", "--out", f"{tmp_path / 'newdir'}/")
    assert rc == 2 and "ends with a slash" in err and len(error_lines(err)) == 1, err
    assert not (tmp_path / "newdir").exists()
    rc, err, _ = quiet_main("sweep", files / "w.toml", "--out", f"{tmp_path / 'newdir'}/", "--check")
    assert rc == 0, err


# ------------------------------------------------------------------ 4. rerun

def test_rerun_refuses_its_input_as_output(files, tmp_path):
    import shutil

    a = tmp_path / "a.h5"
    shutil.copyfile(files / "ref.h5", a)
    before = a.read_bytes()
    os.symlink(a, tmp_path / "link.h5")
    for out in (a, tmp_path / "link.h5", tmp_path / "." / "a.h5"):
        rc, err, _ = quiet_main("rerun", a, "--out", out, "--overwrite")
        assert rc == 2 and len(error_lines(err)) == 1 and "is the input store" in err, err
    assert a.read_bytes() == before and partials(tmp_path) == []
    os.mkfifo(tmp_path / "pipe.h5")                            # an input that would block HDF5
    for args in (("rerun", tmp_path / "pipe.h5", "--out", tmp_path / "n.h5"),
                 ("plot", "shapes", tmp_path / "pipe.h5", "--out", tmp_path / "n.png")):
        rc, err, _ = quiet_main(*args, device=args[0] == "rerun")
        assert rc == 2 and "not a regular file" in err, err


def test_rerun_reads_its_input_once_and_stores_its_initial_states(files, tmp_path, monkeypatch):
    import shutil

    from warp_filament import api

    a = tmp_path / "a.h5"
    shutil.copyfile(files / "ref.h5", a)
    real = api.run

    def run_then_rewrite_input(*args, **kw):       # another process rewrites the input meanwhile
        r = real(*args, **kw)
        with h5py.File(a, "r+") as h:
            h["q"][0, -1, 3] += 1.0
        return r
    monkeypatch.setattr(api, "run", run_then_rewrite_input)
    rc, err, out = quiet_main("rerun", a, "--out", tmp_path / "b.h5")
    assert rc == 0 and "identical" in out, err + out          # compared with what was read at the start
    with h5py.File(tmp_path / "b.h5", "r") as h:
        init = h["scene"].attrs["initial_file"]
        assert init in ("", b""), init                          # no temporary path named
        np.testing.assert_array_equal(h["initial_q"][()], store.read(files / "ref.h5")["initial_q"])
    assert store.compare(tmp_path / "b.h5", files / "ref.h5") == []


# ------------------------------------------------------------------ 5. SIGTERM and SIGHUP as SIGINT

def fault_env(fault):
    return {**env(), "WARP_FILAMENT_FAULT": fault}


def stop_after(args, first_words, sig, tmp):
    """Start the CLI, wait for a stderr line starting with ``first_words``, send ``sig``; returns
    (status, stderr)."""
    p = subprocess.Popen(cmd(*args), env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen = []
    for line in p.stderr:
        seen.append(line)
        if line.strip().startswith(first_words):
            break
    assert p.poll() is None, "".join(seen)
    p.send_signal(sig)
    _, rest = p.communicate(timeout=120)
    return p.returncode, "".join(seen) + rest


def cli_lines(err):
    return [ln for ln in err.splitlines() if ln.startswith("warp-filament") or "Traceback" in ln]


def test_sigterm_mid_run_and_sighup_mid_write(files, tmp_path):
    long = tmp_path / "long.toml"
    long.write_text(SCENE.replace("uniform_steps = 200", "uniform_steps = 40000"))
    rc, err = stop_after(("run", long, "--out", tmp_path / "x.h5"), "step ", signal.SIGTERM, tmp_path)
    assert rc == 143, err[-2000:]
    assert cli_lines(err) == ["warp-filament: terminated (SIGTERM) (a sweep or map resumes with the same command)"]
    assert not (tmp_path / "x.h5").exists() and partials(tmp_path) == []
    for fault, code in (("store:written=HUP", 129), ("store:written=TERM", 143)):
        p = subprocess.run(cmd("run", files / "s.toml", "--out", tmp_path / "y.h5"), env=fault_env(fault),
                           capture_output=True, text=True)
        assert p.returncode == code and len(cli_lines(p.stderr)) == 1, p.stderr[-2000:]
        assert not (tmp_path / "y.h5").exists() and partials(tmp_path) == []
    assert quiet_main("run", files / "s.toml", "--out", tmp_path / "y.h5", "--allow-flagged")[0] == 0
    assert store.compare(tmp_path / "y.h5", files / "ref.h5") == []


def test_sigterm_mid_sweep_then_resume_bit_for_bit(files, tmp_path):
    long = tmp_path / "long.toml"
    long.write_text(SWEEP.replace("uniform_steps = 200", "uniform_steps = 100000"))
    out = tmp_path / "a"
    rc, err = stop_after(("sweep", long, "--out", out), "2/9 runs", signal.SIGTERM, tmp_path)
    assert rc == 143 and len(cli_lines(err)) == 1 and "terminated (SIGTERM)" in err, err[-2000:]
    assert partials(out) == [] and not (out / "sweep.h5").exists()
    assert (out / "batches" / "batch_00000.h5").exists()
    rc, err, _ = quiet_main("sweep", long, "--out", out)
    assert rc == 0 and "damaged" not in err, err
    assert quiet_main("sweep", long, "--out", tmp_path / "whole")[0] == 0
    assert store.compare(out / "sweep.h5", tmp_path / "whole" / "sweep.h5") == []
    ref = files / "ref" / "sweep.h5"
    for k, fault in enumerate(("batch:written@3=TERM", "batch:written@2=HUP", "assemble:written=TERM")):
        out = tmp_path / f"f{k}"
        p = subprocess.run(cmd("sweep", files / "w.toml", "--out", out), env=fault_env(fault),
                           capture_output=True, text=True)
        assert p.returncode in (129, 143) and len(cli_lines(p.stderr)) == 1, p.stderr[-2000:]
        assert partials(out) == []
        rc, err, _ = quiet_main("sweep", files / "w.toml", "--out", out)
        assert rc == 0 and "damaged" not in err, err
        assert store.compare(out / "sweep.h5", ref) == []


# ------------------------------------------------------------------ 6. exit codes and edge cases

H5_FULL = ("Can't write data (file write failed: time = Wed Dec 23 00:00:00 2026, filename = 'x', "
           "file descriptor = 5, errno = 28, error message = 'No space left on device', buf = 0x1, "
           "total write size = 4096, bytes this sub-write = 4096, bytes actually written = "
           "18446744073709551615, offset = 0)")


@pytest.mark.parametrize("failure", [OSError(errno.ENOSPC, "No space left on device"), OSError(H5_FULL),
                                     PermissionError(errno.EACCES, "Permission denied")])
def test_a_failing_environment_is_exit_74_not_bad_input(files, tmp_path, monkeypatch, failure):
    def broken(tmp, *a, **kw):
        Path(tmp).write_bytes(b"half")
        raise failure
    monkeypatch.setattr(store, "_write", broken)
    rc, err, _ = quiet_main("run", files / "s.toml", "--out", tmp_path / "x.h5")
    assert rc == 74 and len(error_lines(err)) == 1 and "environment failure" in err, err
    assert list(tmp_path.iterdir()) == []


def test_permission_lost_at_the_rename_and_a_full_disk_mid_sweep(files, tmp_path, monkeypatch):
    from warp_filament import sweep

    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (_ for _ in ()).throw(PermissionError(errno.EACCES, "Permission denied", str(b))))
    rc, err, _ = quiet_main("run", files / "s.toml", "--out", tmp_path / "x.h5", "--overwrite")
    assert rc == 74 and "Permission denied" in err and len(error_lines(err)) == 1, err
    monkeypatch.setattr(os, "replace", real)
    assert list(tmp_path.iterdir()) == []
    calls = []
    write = sweep._write_batch

    def full_on_third(*a, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return write(*a, **kw)
    monkeypatch.setattr(sweep, "_write_batch", full_on_third)
    rc, err, _ = quiet_main("sweep", files / "w.toml", "--out", tmp_path / "sw")
    assert rc == 74 and len(error_lines(err)) == 1, err
    monkeypatch.setattr(sweep, "_write_batch", write)
    assert quiet_main("sweep", files / "w.toml", "--out", tmp_path / "sw")[0] == 0
    assert store.compare(tmp_path / "sw" / "sweep.h5", files / "ref" / "sweep.h5") == []


@pytest.mark.parametrize("text, key", [
    ("[map]\nbu = [1.0, 1979-05-27]\nstart_points = 2\n", "map.bu[1]"),
    ("[map]\nbu = [1.0, 10.0]\nstart_points = 07:32:00\n", "map.start_points"),
    ("when = 1979-05-27T07:32:00Z\n[map]\nbu = [1.0, 10.0]\n", "when")])
def test_a_toml_date_in_a_map_file_is_one_line(tmp_path, text, key):
    mp = tmp_path / "m.toml"
    mp.write_text(SCENE.replace("[ensemble]\nruns = 6\n", "") + text)
    rc, err, _ = quiet_main("map", mp, "--out", tmp_path / "m", "--check")
    assert rc == 2 and error_lines(err) and len(err.strip().splitlines()) == 1 and key in err, err


@pytest.mark.parametrize("args, words", [(["--runs", "-5"], "--runs"), (["--runs=0"], "--runs"),
                                         (["--steps", "0"], "--steps"), (["--max-gib", "-1"], "--max-gib"),
                                         (["--steps", "10", "--block-dim", "-3"], "--block-dim")])
def test_bench_counts_out_of_range_are_one_line(args, words):
    rc, err, _ = quiet_main("bench", "--solver", "chain", *args)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and words in err and "Traceback" not in err, err


def test_device_and_progress_arguments_are_checked_in_the_api(files, tmp_path):
    from warp_filament import Scene, api

    sc = Scene(n_segments=6, bu=50.0, runs=2, steps=200, growth_m=8, output_times=5)
    for kw, words in (({"device": 3}, "device"), ({"device": "gpu7"}, "device"), ({"progress": 3}, "progress")):
        with pytest.raises(ValueError, match=words):              # SceneError is a ValueError
            api.run(sc, **kw)
        with pytest.raises(ValueError, match=words):
            api.run_to_store(sc, tmp_path / "x.h5", **kw)
    assert not (tmp_path / "x.h5").exists()


def test_plot_errors_name_the_path(files, tmp_path):
    for kind, extra in (("peaks", []), ("classes", []), ("shapes", ["--point", "0"])):
        rc, err, _ = quiet_main("plot", kind, files / "ref.h5", "--out", tmp_path / "p.png", *extra, device=False)
        assert rc == 2 and len(error_lines(err)) == 1 and str(files / "ref.h5") in err, (kind, err)
    assert not (tmp_path / "p.png").exists()


# ------------------------------------------------------------------ numbers at the edge

@pytest.mark.parametrize("scheme", ["bdf1", "bdf2", "bdf3", "bdf4"])
def test_the_first_step_floor_keeps_the_scheme_tables_finite(scheme):
    from warp_filament import schemes, validate
    from warp_filament.grid import make_grid

    for extra in range(0, schemes.max_predictor_extra(scheme) + 1):
        floor = validate.table_floor(scheme, extra)
        grid = make_grid(2000, floor, 64, 2001)
        arrays = (*schemes.tables(scheme, grid), *schemes.predictor(scheme, grid, extra))
        assert np.all(np.diff(grid) > 0) and all(np.all(np.isfinite(a)) for a in arrays), (scheme, extra)


def test_tiny_noise_or_first_step_is_refused_naming_the_field(files, tmp_path):
    from warp_filament import Scene, api, validate
    from warp_filament.scene import SceneError

    with pytest.raises(SceneError, match="initial.noise_variance"):
        Scene(bu=100.0, noise_variance=1e-200)
    with pytest.raises(SceneError, match="integrator.first_step"):
        Scene(bu=100.0, first_step=1e-200)
    ok = Scene(bu=100.0, noise_variance=1e-30)                 # docs/stability.md: held
    assert api.first_step(ok) >= validate.table_floor("bdf3")
    just = Scene(bu=100.0, noise_variance=1e-88)               # the derived first step is api.first_step's
    assert validate.table_floor("bdf3") <= api.first_step(just)
    for text, key in (("noise_variance = 1e-200", "initial.noise_variance"), ("first_step = 1e-200", "first_step")):
        s = tmp_path / "tiny.toml"
        s.write_text(SCENE.replace("[initial]\n", f"[initial]\n{text}\n" if "noise" in text else "[initial]\n")
                     .replace("[integrator]\n", "[integrator]\n" + ("" if "noise" in text else text + "\n")))
        rc, err, _ = quiet_main("run", s, "--out", tmp_path / "x.h5", "--check")
        assert rc == 2 and len(error_lines(err)) == 1 and key in err and "overflow" in err, err


def test_zz_report():
    path = os.environ.get("WARP_FILAMENT_CONTRACT_REPORT")
    if path:
        import json

        old = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        old.update({f"robustness: {k}": v for k, v in COUNTS.items()})
        Path(path).write_text(json.dumps(old, indent=1))
