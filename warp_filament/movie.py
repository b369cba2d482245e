"""Animations of shapes: ``warp-filament plot movie STORE --run i [--point p] --out F.gif|F.mp4``.

One frame per record of the run (numbered, so that no two frames are alike and a GIF
writer merges none): the node polyline (/nodes; the x-y projection of a 3D store),
its ends marked, drawn in its final class's colour (``plots.CLASS_COLOURS``), the time
(t / t_final and t) and the class in the title.  The axes
are fixed over the whole run (lengths in L).  ``.gif``: matplotlib's PillowWriter (needs Pillow);
``.mp4``: FFMpegWriter (needs ffmpeg on PATH).  Drawn on a ``Figure`` with an Agg canvas: pyplot
and the user's backend are left alone.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import numpy as np

WRITERS = {".gif": "pillow", ".mp4": "ffmpeg"}


def run_frames(path, run: int = 0, point: int | None = None) -> dict:
    """The records of one run: 'nodes' (n_times, N+1, dim) in L, 'tau' (n_times,) t / t_final,
    't' (n_times,) physical times (None for a sweep point) and 'class' (its final class name)."""
    from .plots import _class_names

    with h5py.File(path, "r") as f:
        sweep = "points" in f
        lead = (point,) if sweep else ()
        if sweep and point is None:
            raise ValueError(f"plot movie: {path} is a sweep store; give --point P (and --run I)")
        shape = f["nodes"].shape
        n_runs = shape[1] if sweep else shape[0]
        if not 0 <= run < n_runs:
            raise ValueError(f"--run {run}: {path} has runs 0..{n_runs - 1}" + (f" at point {point}" if sweep else ""))
        if sweep and not 0 <= point < shape[0]:
            raise ValueError(f"--point {point}: the sweep has points 0..{shape[0] - 1}")
        nodes = f["nodes"][lead + (run,)]
        tau = f["tau"][()]
        t = f["t"][()] if "t" in f and not sweep else None
    names = _class_names(path, point)
    return {"nodes": nodes, "tau": tau, "t": t, "class": names[run] if names else "?"}


def _writer(out: Path, fps: int):
    """The matplotlib animation writer for the file's suffix; ValueError when it is not available."""
    from matplotlib import animation

    kind = WRITERS.get(out.suffix.lower())
    if kind is None:
        raise ValueError(f"plot movie: --out {out} must end in .gif or .mp4")
    if kind == "pillow":
        try:
            import PIL  # noqa: F401
        except ImportError:
            raise ValueError("plot movie: a GIF needs Pillow (pip install pillow); or write .mp4 with ffmpeg") from None
        return animation.PillowWriter(fps=fps)
    if shutil.which("ffmpeg") is None:
        raise ValueError("plot movie: an MP4 needs ffmpeg on PATH; or write .gif (Pillow)")
    return animation.FFMpegWriter(fps=fps)


def _limits(xy: np.ndarray) -> tuple:
    """((x0, x1), (y0, y1)) spanning every finite node of every frame, square, with a margin."""
    ok = np.isfinite(xy).all(axis=-1)
    pts = xy[ok] if ok.any() else np.zeros((1, 2))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, half = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 0.1) * 1.1
    return (c[0] - half, c[0] + half), (c[1] - half, c[1] + half)


def movie(path, out, *, run: int = 0, point: int | None = None, fps: int = 10, dpi: int = 80) -> Path:
    """Write the animation of run ``run`` (of point ``point`` of a sweep store) to ``out`` (.gif or
    .mp4), one frame per record; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out)
    writer = _writer(out, fps)
    rec = run_frames(path, run, point)
    xy = rec["nodes"][..., :2]
    fig = Figure(figsize=(4, 4))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    from .plots import CLASS_COLOURS

    (line,) = ax.plot([], [], "-", lw=1.5, color=CLASS_COLOURS.get(rec["class"], "tab:blue"))
    (ends,) = ax.plot([], [], "o", ms=3, color="k")
    xl, yl = _limits(xy)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_aspect("equal")
    ax.set_xlabel("x (L)")
    ax.set_ylabel("y (L)")
    where = f"point {point}, " if point is not None else ""
    title = ax.set_title("", fontsize=8)
    with writer.saving(fig, str(out), dpi):
        for i in range(xy.shape[0]):
            line.set_data(xy[i, :, 0], xy[i, :, 1])
            ends.set_data(xy[i, [0, -1], 0], xy[i, [0, -1], 1])
            when = (f"record {i + 1}/{xy.shape[0]}: t / t_final = {rec['tau'][i]:.4g}"   # distinct per frame
                    + (f", t = {rec['t'][i]:.3g}" if rec["t"] is not None else ""))
            title.set_text(f"{where}run {run}: {rec['class']} (final class)\n{when}")
            writer.grab_frame()
    return out
