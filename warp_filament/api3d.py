"""Python entry points of 3D scenes (filament.dimension = 3): run a scene, write its store.

``api.run`` and ``api.run_to_store`` hand a 3D scene to these; a 2D scene never imports this module
(nor compiles anything of 3D).
"""
from __future__ import annotations


from . import validate
from .engine3d import DEFAULT_SPIN_DRAG, BatchResult3D, simulate3d
from .scene import Scene, initial_states3d


def params3d(scene: Scene, *, first_step: float | None = None, steps: int | None = None) -> dict:
    """Keyword arguments of ``engine3d.simulate3d`` that a 3D scene decides (defaults filled in);
    first_step (units of t_final) and steps: the sweep's shared grid (default: the scene's)."""
    from .api import first_step as scene_first_step

    fs = scene_first_step(scene) if first_step is None else first_step
    return dict(twist_ratio=1.0 if scene.twist_ratio is None else scene.twist_ratio,
                spin_drag=DEFAULT_SPIN_DRAG if scene.spin_drag is None else scene.spin_drag,
                end_moment=0.0 if scene.end_moment is None else scene.end_moment,
                twist_bc=scene.twist_bc or "free", scheme=scene.scheme,
                steps=scene.n_steps if steps is None else steps, first_step=fs, growth_m=scene.growth_m, n_times=scene.output_times,
                log_times=scene.output_log_times, precision=scene.precision, max_newton=scene.max_newton,
                clamp_on=scene.clamp is not None, forces=scene.output_forces)


def run3d(scene: Scene, *, device: str | None = None, progress: bool = False, states=None) -> BatchResult3D:
    """Integrate every run of a 3D scene in one batch; states: (p0, x1) from ``initial_states3d``.
    Checked first (``validate.preflight_run``, its 3D path): the states match the scene, the device
    name, the records fit the host memory and one run the device (the 3D estimates)."""
    from .api import _progress_printer
    from .guards import check_call

    check_call(device, progress)
    if not isinstance(scene, Scene) or scene.dimension != 3:
        raise validate.SceneError("run3d needs a scene with filament.dimension = 3")
    validate.preflight_run(scene, device=device, states=states)
    p0, x1 = initial_states3d(scene) if states is None else states
    return simulate3d(p0, x1, scene.bu, scene.a, scene.clamp or 0.0, scene.gamma, scene.t_end, **params3d(scene),
                      device=device, progress=_progress_printer(runs=scene.runs) if progress else None)


def run3d_to_store(scene: Scene, out, *, device: str | None = None, overwrite: bool = False,
                   progress: bool = False):
    """run3d() and write the 3D store ``out`` (``store.write``); returns (result, path).  Before
    computing, ``validate.preflight_run`` checks ``out`` (a writable file path, FileExistsError unless
    overwrite) and the disk room for the 3D store (``validate.store_bytes``, dimension 3), on top of
    what ``run3d`` checks: a run on a full disk is refused before it computes."""
    from . import store
    from .guards import check_call

    check_call(device, progress)
    if not isinstance(scene, Scene) or scene.dimension != 3:
        raise validate.SceneError("run3d_to_store needs a scene with filament.dimension = 3")
    validate.preflight_run(scene, out, overwrite=overwrite, device=device)
    p0, x1 = initial_states3d(scene)
    result = run3d(scene, device=device, progress=progress, states=(p0, x1))
    return result, store.write(out, scene, result, p0, overwrite=overwrite)


__all__ = ["run3d", "run3d_to_store", "params3d"]
