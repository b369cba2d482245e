"""Python entry points: run a scene and get its records, or write them to a store."""
from __future__ import annotations

import sys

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
        return _params3d(scene, first_step, steps)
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


def _params3d(scene: Scene, fs: float | None = None, steps: int | None = None) -> dict:
    """The options of ``engine3d.simulate3d`` that a 3D scene decides, as flat keywords of ``options``
    (``options.split`` sorts them; the 3D keys the scene leaves unset take ``options.Rod``'s
    defaults); fs (first step, units of t_final) and steps: the sweep's shared grid (default: the
    scene's)."""
    rod = {key: getattr(scene, key) for key in ("twist_ratio", "spin_drag", "end_moment", "twist_bc")
           if getattr(scene, key) is not None}
    return dict(**rod, scheme=scene.scheme, steps=scene.n_steps if steps is None else steps,
                first_step=first_step(scene) if fs is None else fs, growth_m=scene.growth_m,
                times=scene.output_times, log_times=scene.output_log_times, precision=scene.precision,
                max_newton=scene.max_newton, newton_test=scene.newton_test, clamp_on=scene.clamp is not None,
                forces=scene.output_forces)


def run(scene: Scene, *, device: str | None = None, progress: bool = False, states=None,
        classify: bool = True) -> BatchResult:
    """Integrate every run of ``scene`` in one batch on ``device`` (default: CUDA if present, else CPU),
    2D or 3D (filament.dimension).  The result holds the records and, with classify, what a store
    holds per run: ``classes`` (runs,) codes, ``class_names`` and ``features``
    (``results.with_classes``).  states: (theta0 (runs, N), x1 (runs, 2)) from ``initial_states``, 3D
    (p0 (runs, N, 4), x1 (runs, 3)) from ``initial_states3d``, if already computed.  Checked first
    (``validate.preflight_run``): scene is a Scene, states match it, the device name, the records fit
    the host memory and one run the device; SceneError (a ValueError) naming the field otherwise."""
    check_call(device, progress)
    from .results import with_classes

    est = validate.preflight_run(scene, device=device, states=states)
    start, x1 = _initial_states(scene) if states is None else states
    result = _simulate(scene, start, x1, est["device"], progress)
    return with_classes(result, scene) if classify else result


def _initial_states(scene: Scene, checked: bool = False):
    """(theta0, x1) of a 2D scene, (p0, x1) of a 3D one (``scene.initial_states`` / ``initial_states3d``)."""
    if scene.dimension == 3:
        from .scene import initial_states3d
        return initial_states3d(scene)
    return initial_states(scene, checked=checked)


def _simulate(scene: Scene, start, x1, device: str, progress: bool):
    """The engine call of a scene that ``validate.preflight_run`` has checked (device resolved):
    ``engine.simulate`` (2D) or ``engine3d.simulate3d`` (3D)."""
    show = _progress_printer(runs=scene.runs) if progress else None
    if scene.dimension == 3:
        from .engine3d import simulate3d
        return simulate3d(start, x1, RunParams(*run_params(scene)), **options.split(**_params3d(scene)),
                          device=device, progress=show)
    call = engine_call(scene, run_params(scene), noise_seeds(scene, np.arange(scene.runs)),
                       first_step=first_step(scene))
    return simulate(start, x1, **call, device=device, progress=show)


def run_to_store(scene: Scene, out, *, device: str | None = None, overwrite: bool = False,
                 progress: bool = False):
    """run() and write the HDF5 store ``out`` (``store.write``: the 2D or the 3D layout); returns
    (result, path).  Before computing, ``validate.preflight_run`` checks ``out`` (a writable file
    path, not a folder, its folder exists, not an existing file unless overwrite: FileExistsError)
    and the disk room for the store, on top of what ``run`` checks: a run on a full disk is refused
    before it computes."""
    from . import store

    check_call(device, progress)
    est = validate.preflight_run(scene, out, overwrite=overwrite, device=device)     # once: run's checks and out's
    start, x1 = _initial_states(scene, checked=True)
    initial = start if scene.dimension == 3 else np.concatenate([x1, start[:, :1], np.diff(start, axis=1)], axis=1)
    result = _simulate(scene, start, x1, est["device"], progress)
    return result, store.write(out, scene, result, initial, overwrite=overwrite)
