"""Python entry points: run a scene and get its records, or write them to a store."""
from __future__ import annotations

import sys
import time

import numpy as np

from . import options, validate
from .effects import kernel_switches, scene_params
from .engine import BatchResult, simulate
from .options import RunParams
from .guards import check_call
from .scene import Scene, initial_states


def _progress_printer(stream=sys.stderr, runs: int | None = None):
    """The progress callback of a batch of ``runs`` runs: ``progress.step_printer`` (steps per run,
    kernel loading, time left from the stepping alone)."""
    from .progress import step_printer

    return step_printer(runs, stream)


def first_step(scene: Scene) -> float | None:
    """The scene's first step in units of t_final (None: estimate it from the initial states).

    For noise starts it depends on the scene alone, so that a run's result does not depend on the
    batch it shares: 1e-5 of the onset time var (N+1) / (8 Bu t_final), the time the ends take to
    eat the shortening that the noise holds on average (h sum theta_i^2 / 2, theta_i a random walk);
    ``engine.auto_first_step`` takes the same fraction of the actual shortening of given states."""
    if scene.first_step is not None:
        return scene.first_step
    if scene.ends == "free":                 # no drive, no singular start: a plain uniform grid
        return 0.5 / scene.n_steps
    if scene.initial_file is not None:
        return None
    onset = scene.noise_variance * (scene.n_segments + 1) / (8.0 * scene.bu * scene.t_end)
    return float(min(1e-5 * onset, 0.1 / scene.n_steps))


def noise_seeds(scene: Scene, runs: np.ndarray) -> np.ndarray:
    """(len(runs),) seeds of the Brownian-force streams: run i draws from its own seed, a function of
    (initial.seed, i) only, so a run's noise does not depend on its batch."""
    return np.array([np.random.default_rng([scene.seed, int(i), 7]).integers(2**31 - 1) for i in runs])


def run_params(scene: Scene) -> tuple:
    """(Bu, a, C, gamma, t_final) of the scene's runs, the per-run positional arguments of
    ``engine.simulate`` (C = 0 when the clamp is off; t_final in tau, default 0.9 / Bu)."""
    return scene.bu, scene.a, scene.clamp or 0.0, scene.gamma, scene.t_end


def simulate_kwargs(scene: Scene, *, first_step: float | None, steps: int | None = None) -> dict:
    """The options of the engine call that a scene decides, as flat keywords of ``options`` (2D:
    ``options.split`` sorts them into Numerics, Physics and SaveAt): scheme, grid, records, precision,
    solver, Newton test, the effects and their parameters.  The one mapping from a scene to the
    engine call, used by ``run`` and by ``sweep.run_sweep``; what it leaves out is per run (initial
    states, ``run_params``, noise seeds) or per call (device, progress).  first_step: in units of
    t_final (``first_step(scene)``, or the sweep's shared one); steps: uniform steps (default the
    scene's ``n_steps``).  A 3D scene: the keywords of ``engine3d.simulate3d``."""
    if getattr(scene, "dimension", 2) == 3:            # the keywords of engine3d.simulate3d
        from .api3d import params3d
        return params3d(scene, first_step=first_step, steps=steps)
    on = kernel_switches(scene)
    return dict(scheme=scene.scheme, steps=scene.n_steps if steps is None else steps, first_step=first_step,
                growth_m=scene.growth_m, times=scene.output_times, log_times=scene.output_log_times,
                precision=scene.precision, solver=scene.solver,
                protocol=scene.protocol, protocol_time=scene.protocol_time,
                forces=on["forces"], ends=scene.ends, **scene_params(scene), max_newton=scene.max_newton,
                clamp_on=on["clamp"], newton_test=scene.newton_test, predictor_extra=scene.predictor_extra)


def engine_call(scene: Scene, params: tuple, seeds, *, first_step: float | None, steps: int | None = None) -> dict:
    """``engine.simulate``'s keywords for a 2D scene: params (Bu, a, C, gamma, t_final), scalars or
    (runs,) arrays, and seeds (runs,) as ``RunParams``, the scene's options sorted by ``options.split``."""
    return dict(params=RunParams(*params, seeds=seeds),
                **options.split(**simulate_kwargs(scene, first_step=first_step, steps=steps)))


def run(scene: Scene, *, device: str | None = None, progress: bool = False, states=None,
        classify: bool = True) -> BatchResult:
    """Integrate every run of ``scene`` in one batch on ``device`` (default: CUDA if present, else CPU).
    The result holds the records and, with classify, what a store holds per run:
    ``classes`` (runs,) codes, ``class_names`` and ``features`` (``results.with_classes``).
    states: (theta0, x1) from ``initial_states(scene)`` if already computed.  Checked first
    (``validate.preflight_run``): scene is a Scene, states match it, the device name, the records fit
    the host memory and one run the device; SceneError (a ValueError) naming the field otherwise.
    A 3D scene (filament.dimension = 3) goes to ``api3d.run3d`` (states: (p0, x1) there)."""
    check_call(device, progress)
    from .results import with_classes

    if getattr(scene, "dimension", 2) == 3:
        from .api3d import run3d
        result = run3d(scene, device=device, progress=progress, states=states)
        return with_classes(result, scene) if classify else result
    est = validate.preflight_run(scene, device=device, states=states)
    theta0, x1 = initial_states(scene) if states is None else states
    result = _simulate(scene, theta0, x1, est["device"], progress)
    return with_classes(result, scene) if classify else result


def _simulate(scene: Scene, theta0, x1, device: str, progress: bool) -> BatchResult:
    """The engine call of a 2D scene that ``validate.preflight_run`` has checked (device resolved)."""
    call = engine_call(scene, run_params(scene), noise_seeds(scene, np.arange(scene.runs)),
                       first_step=first_step(scene))
    return simulate(theta0, x1, **call, device=device, progress=_progress_printer(runs=scene.runs) if progress else None)


def run_to_store(scene: Scene, out, *, device: str | None = None, overwrite: bool = False,
                 progress: bool = False):
    """run() and write the HDF5 store ``out``; returns (result, path).  Before computing,
    ``validate.preflight_run`` checks ``out`` (a writable file path, not a folder, its folder exists,
    not an existing file unless overwrite: FileExistsError) and the disk room for the store, on top of
    what ``run`` checks."""
    from . import store

    check_call(device, progress)
    if getattr(scene, "dimension", 2) == 3:          # 3D: its own store layout (store3d.py)
        from .api3d import run3d_to_store
        return run3d_to_store(scene, out, device=device, overwrite=overwrite, progress=progress)
    est = validate.preflight_run(scene, out, overwrite=overwrite, device=device)     # once: run's checks and out's
    theta0, x1 = initial_states(scene, checked=True)
    q0 = np.concatenate([x1, theta0[:, :1], np.diff(theta0, axis=1)], axis=1)
    result = _simulate(scene, theta0, x1, est["device"], progress)
    return result, store.write(out, scene, result, q0, overwrite=overwrite)
