"""Sweeps on Dask distributed: one worker process per Warp device, one task per batch.

``warp-filament sweep FILE --out DIR --workers K`` starts a local Dask cluster (K worker processes,
one thread each; ``--workers auto``: one per visible GPU, pinned with CUDA_VISIBLE_DEVICES, or one
per CPU core when there is no GPU); ``--scheduler ADDRESS`` sends the batches to an existing
scheduler instead (``dask scheduler`` / ``dask worker``, dask-jobqueue on SLURM: see docs/distributed.md).

A batch is a pure task ``batch_task(definition, b, out_dir, device) -> batch file``: the worker
rebuilds the sweep from its definition (the parsed TOML), integrates batch b with
``sweep.run_batch`` and writes ``DIR/batches/batch_NNNNN.h5`` itself under a temporary name unique
to the process, then renames it.  The output folder must therefore be on a filesystem that the
workers and the client share (on one machine it always is); the client checks that it sees every
file a worker reports.  Nothing but a few small dicts crosses the network.

Faults: a worker that dies mid-batch (SIGKILL, out of memory, node lost) loses only that batch:
the scheduler runs it again on another worker, up to ``distributed.scheduler.allowed-failures``
times (default 3) for the same batch; the nanny of a local cluster restarts the dead worker.  A
batch that raises (bad input, a device the worker does not have, an output folder it cannot write)
is not retried: the sweep stops with the batch's one-line message.  A killed client loses no batch
file that was written; the same command resumes from the files in DIR/batches (the workers of a
local cluster exit with their parent; a batch they were writing is left as a ``.partial`` file).

This module imports dask only when called: without ``--workers`` / ``--scheduler`` nothing of it
runs.
"""
from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
import socket
import sys
import time
import warnings
from pathlib import Path

from . import batches
from .scene import SceneError

DEVICE_ENV = "WARP_FILAMENT_DEVICE"      # a worker's own device, set by the local cluster (or by the user)


def parse_workers(value: str):
    """``--workers``: a positive integer, or 'auto'."""
    if value == "auto":
        return "auto"
    try:
        k = int(value)
    except ValueError:
        k = 0
    if k < 1:
        raise ValueError(f"--workers must be a positive integer or 'auto', got {value!r}")
    return k


def _require_dask():
    if importlib.util.find_spec("distributed") is None:
        raise SceneError("--workers / --scheduler need Dask distributed: pip install 'warp_filament[cluster]' "
                         "(or pip install 'dask[distributed]')")


def _visible_gpus() -> list[str]:
    """Physical ids of the CUDA devices this process may use (CUDA_VISIBLE_DEVICES respected)."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    n = wp.get_cuda_device_count()
    env = os.environ.get("CUDA_VISIBLE_DEVICES")
    if env is not None and env.strip():
        ids = [s.strip() for s in env.split(",") if s.strip()]
        return ids[:n]
    return [str(i) for i in range(n)]


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                               # pragma: no cover (not Linux)
        return os.cpu_count() or 1


def local_worker_envs(workers, device: str | None = None) -> tuple[list[dict], str]:
    """Environment of each worker of a local cluster, and a one-line description.

    workers: a positive int or 'auto'; device: the --device option (None, 'auto' or 'cuda': GPUs if
    there are any, each worker pinned to one card by CUDA_VISIBLE_DEVICES and using its 'cuda:0';
    'cpu': CPU workers; anything else is handed to every worker as is, for it to accept or refuse).
    'auto' makes one worker per visible GPU, or one per CPU core when the workers run on the CPU."""
    gpus = _visible_gpus() if device in (None, "auto", "cuda") else []
    if gpus:
        k = len(gpus) if workers == "auto" else workers
        envs = [{"CUDA_VISIBLE_DEVICES": gpus[i % len(gpus)], DEVICE_ENV: "cuda:0"} for i in range(k)]
        per = {g: sum(e["CUDA_VISIBLE_DEVICES"] == g for e in envs) for g in gpus}
        desc = f"{k} GPU worker{'s' * (k != 1)} (" + ", ".join(f"GPU {g}: {n}" for g, n in per.items() if n) + ")"
        return envs, desc
    dev = "cpu" if device in (None, "auto") else device
    k = _cpu_count() if workers == "auto" else workers
    env = {DEVICE_ENV: dev}
    if dev == "cpu":
        env["CUDA_VISIBLE_DEVICES"] = ""                # CPU workers: skip CUDA initialisation
    return [dict(env) for _ in range(k)], f"{k} {'CPU' if dev == 'cpu' else repr(dev)} worker{'s' * (k != 1)}"


def _worker_pythonpath() -> str:
    """PYTHONPATH for local workers: this package's folder first when it is not an installed one (a
    source checkout run in place), so that the workers import the same warp_filament as the client."""
    import site

    root = str(Path(__file__).resolve().parent.parent)
    path = os.environ.get("PYTHONPATH", "")
    installed = {str(Path(p).resolve()) for p in site.getsitepackages() + [site.getusersitepackages()]}
    if root in installed or root in path.split(os.pathsep):
        return path
    return root + (os.pathsep + path if path else "")


def dashboard_line(link: str | None) -> str:
    if importlib.util.find_spec("bokeh") is None:
        return "dashboard: not available (it needs bokeh: pip install 'bokeh>=3.1')"
    return f"dashboard: {link}" if link else "dashboard: off"


@contextlib.contextmanager
def dask_client(workers=None, scheduler: str | None = None, device: str | None = None, stream=sys.stderr):
    """A dask.distributed Client on a new local cluster (``workers``: int or 'auto') or on the existing
    scheduler at ``scheduler`` (an address such as tcp://host:8786, or the JSON file written by
    ``dask scheduler --scheduler-file``); prints the cluster and its dashboard address on ``stream``; closes
    what it started on exit."""
    _require_dask()
    import dask
    from distributed import Client, Nanny, Scheduler, SpecCluster

    cluster = None
    if scheduler is not None:
        try:
            if os.path.isfile(scheduler):          # a --scheduler-file of `dask scheduler` / `dask worker`
                client = Client(scheduler_file=scheduler, timeout="30s")
            else:
                client = Client(scheduler, timeout="30s")
        except (OSError, TimeoutError, ValueError) as e:
            raise SceneError(f"--scheduler {scheduler}: cannot connect: {str(e).splitlines()[0]}") from None
        n = len(client.scheduler_info().get("workers", {}))
        stream.write(f"Dask scheduler {scheduler}: {n} workers now"
                     + ("" if n else " (batches wait for workers to join)") + "\n")
        try:
            link = client.dashboard_link if "dashboard" in client.scheduler_info().get("services", {}) else None
        except Exception:                                   # noqa: BLE001 (only a line of information)
            link = None
        stream.write(f"dashboard: {link}\n" if link else "dashboard: not served by this scheduler "
                     "(it needs bokeh where the scheduler runs)\n")
    else:
        envs, desc = local_worker_envs(workers, device)
        bokeh = importlib.util.find_spec("bokeh") is not None
        opts = {"nthreads": 1, "memory_limit": 0, "host": "127.0.0.1", "dashboard": False,
                "silence_logs": logging.CRITICAL}
        specs = {i: {"cls": Nanny, "options": {**opts, "env": {**env, "PYTHONPATH": _worker_pythonpath()}}}
                 for i, env in enumerate(envs)}
        sched = {"cls": Scheduler, "options": {"host": "127.0.0.1", "dashboard": bokeh,      # no bokeh: the
                                               "dashboard_address": ":8787" if bokeh else ":0"}}  # health page only
        # worker-saturation 1.0: a worker holds only the batch it runs (the rest wait on the scheduler), so
        # a dead worker loses exactly one batch and long batches balance over the workers
        with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Port .* is already in use")    # a free one is taken
            try:
                cluster = SpecCluster(workers=specs, scheduler=sched, silence_logs=logging.CRITICAL,
                                      name="warp-filament")
            except Exception as e:                          # noqa: BLE001 (reported in one line)
                raise SceneError(f"could not start a local Dask cluster of {len(envs)} workers: {_one_line(e)} "
                                 "(a script that starts one needs an `if __name__ == '__main__':` guard)") from None
        client = Client(cluster)
        stream.write(f"local Dask cluster: {desc}, scheduler {cluster.scheduler_address}\n")
        stream.write(dashboard_line(cluster.dashboard_link if bokeh else None) + "\n")
    stream.flush()
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ----------------------------------------------------------------------------------------------- worker side

_SWEEPS: dict = {}


def _sweep_of(definition: dict, digest: str):
    """The Sweep of a definition, rebuilt once per worker process (and checked against its digest)."""
    from .sweep import sweep_from_dict

    if digest not in _SWEEPS:
        sw = sweep_from_dict({**definition["scene"], "sweep": definition["sweep"]})
        if sw.digest != digest:
            raise SceneError(f"the sweep rebuilt on worker {socket.gethostname()} has digest {sw.digest}, "
                             f"not {digest}: different warp_filament versions on client and worker?")
        _SWEEPS[digest] = sw
    return _SWEEPS[digest]


def batch_task(definition: dict, digest: str, b: int, out_dir: str, device: str | None = None) -> dict:
    """Dask task: compute batch b of the sweep and write its file (unless a file of this sweep is
    already there); returns {'batch', 'runs', 'path', 'host', 'device'}.  Any failure is raised as a
    SceneError with one line naming the batch, the worker host and the cause."""
    import h5py

    from . import quiet
    from .sweep import batch_path, run_batch

    quiet.init()            # no banner or no-driver warning per worker process: they would bury the progress line
    dev = device or os.environ.get(DEVICE_ENV) or None
    try:
        sweep = _sweep_of(definition, digest)
        f = batch_path(out_dir, b)
        # written meanwhile (a presumed-dead worker, another client): kept when it proves to be this batch
        if not (f.exists() and batches.problem(f, sweep, b) is None):
            f = run_batch(sweep, b, out_dir, device=dev)
        with h5py.File(f, "r") as h:
            runs, written_on = len(h["run"]), str(h.attrs["device"])
    except Exception as e:                                  # noqa: BLE001 (reported, in one line)
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if not isinstance(e, ValueError):
            msg = f"{type(e).__name__}: {msg}"
        raise SceneError(f"batch {b} (worker on {socket.gethostname()}): {msg}") from None
    return {"batch": b, "runs": runs, "path": str(f), "host": socket.gethostname(), "device": written_on}


# ----------------------------------------------------------------------------------------------- client side

def _pending(sweep, out: Path):
    """(runs already on disk, [(batch index, runs)] still to compute) of a sweep in out."""
    from .sweep import _batches, batch_path

    done, todo = 0, []
    for b, pi, _ in _batches(sweep):
        f = batch_path(out, b)
        if f.exists() and batches.problem(f, sweep, b) is None:     # proven; else computed again
            done += len(pi)
        else:
            todo.append((b, len(pi)))
    return done, todo


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def run_sweep_distributed(sweep, out_dir, client, *, device: str | None = None, stream=sys.stderr) -> Path:
    """Run (or resume) a sweep on the workers of a dask.distributed ``client``: one task per missing
    batch file, one progress line for the whole sweep (runs done, runs/s, time left), then the merged
    store DIR/sweep.h5 assembled on the client, identical to ``sweep.run_sweep``'s.  Returns its path."""
    from distributed import KilledWorker, as_completed

    from .sweep import _first_step, assemble

    out = Path(out_dir).resolve()
    (out / "batches").mkdir(parents=True, exist_ok=True)
    total = len(sweep.points) * sweep.runs_per_point
    done, todo = _pending(sweep, out)
    futures = {}
    for b, n in todo:
        fut = client.submit(batch_task, sweep.definition, sweep.digest, b, str(out), device,
                            key=f"warp-filament-batch-{sweep.digest}-{b:05d}", retries=0, pure=False)
        futures[fut] = (b, n)
    tty = getattr(stream, "isatty", lambda: False)()
    t0 = time.perf_counter()
    new = 0
    seen = [0.0, 0]                                         # (when, workers): asked at most every 2 s
    try:
        for fut in as_completed(list(futures)):
            b, n = futures[fut]
            if fut.status == "error":
                exc = fut.exception()
                if isinstance(exc, KilledWorker):
                    allowed = int(getattr(exc, "allowed_failures", 0))
                    raise SceneError(f"batch {b}: {allowed + 1} worker{'s' * (allowed > 0)} died while running it "
                                     f"(more than distributed.scheduler.allowed-failures = {allowed}); out of memory? "
                                     "The batch files written so far are kept: the same command resumes")
                raise SceneError(_one_line(exc) if str(exc).startswith(f"batch {b} ")
                                 else f"batch {b}: {_one_line(exc)}")
            if fut.status == "cancelled":
                raise SceneError(f"batch {b} was cancelled (lost the scheduler?); run the same command again to resume")
            res = fut.result()
            if not Path(res["path"]).exists():
                raise SceneError(f"batch {b} was written by a worker on {res['host']} to {res['path']}, which this "
                                 "client does not see: the output folder must be on a filesystem shared by the "
                                 "workers and the client")
            new += n
            done += n
            rate = new / (time.perf_counter() - t0)
            left = (total - done) / rate if rate > 0 else float("nan")
            if time.perf_counter() - seen[0] > 2.0:
                seen[:] = [time.perf_counter(), len(client.nthreads())]
            nw = seen[1]
            msg = f"  {done}/{total} runs  {rate:8.1f} runs/s  ~{left:7.1f} s left  ({nw} worker{'s' * (nw != 1)})"
            stream.write(("\r" + msg) if tty else (msg + "\n"))
            stream.flush()
        if tty and futures:
            stream.write("\n")
        again = _rerun_count(client, [f.key for f in futures])
        if again:
            stream.write(f"  {again} batch{'es' if again > 1 else ''} lost {'their' if again > 1 else 'its'} "
                         "worker mid-run and ran again on another\n")
    except BaseException:
        client.cancel(list(futures))
        raise
    return assemble(sweep, out, _first_step(sweep))


def _suspicious(dask_scheduler, keys):
    """(On the scheduler) how many times each task lost its worker while running."""
    return {k: dask_scheduler.tasks[k].suspicious for k in keys if k in dask_scheduler.tasks}


def _rerun_count(client, keys) -> int:
    """Batches that were running on a worker when it died (and so ran again); 0 when the scheduler
    does not say (it may refuse run_on_scheduler)."""
    try:
        return sum(1 for n in client.run_on_scheduler(_suspicious, keys=keys).values() if n > 0)
    except Exception:                                       # noqa: BLE001 (an optional report)
        return 0
