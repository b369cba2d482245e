"""Figures from stores (matplotlib ``Figure`` objects, saved as PNG; pyplot and the backend are left
alone): the paper's panels.

Run stores (``warp-filament run``): ``shapes`` (Fig. 4: snapshots on one common scale with a
Fourier-plane (a_1, a_2) column; for a sweep store one row per point and per other class found
there, ``shape_rows``, or the rows (point, run) given), ``fourier`` (Fig. 7: the (a_1, a_2) paper
amplitudes along each run, time-coloured, with shapes overlaid), ``fourier3d`` (a_1, a_2, a_3),
``modes`` (Fig. 6 heatmaps of the paper's a_k = |A_k| over linear and log time, with the early
shapes below; ``modes(..., amplitude="sine")`` the sine |b_k|), ``forces`` (f_0x, f_0y against
t), ``peaks`` (T_k against k^(1/4) with the fit T_k = T0 exp(-beta k^(1/4)); needs
output.log_times).  ``peak_collapse`` (Python only: several run stores) draws Fig. 6 right,
[ln(1/T_k)]^4 against k across Bu; ``store_peak_fit`` the fit with its variants (fit range, sine
modes, t / t_final, window).  Sweep stores (``warp-filament sweep``):
``classes`` (class fractions with Wilson intervals against the first axis), ``regions`` (the
(Bu, a) region map: which classes coexist at each point) and ``forcemap`` (sgn(f)|f|^(1/2) over
(t, Bu), run 0).  ``noisemap`` reads the JSON of ``studies/noise_map.py``: loop and knot fractions against Bu, one curve per initial noise variance.
``movie`` (``movie.py``): an animation of one run's shapes (GIF or MP4).

``plot`` checks the store first (``check_store``: one ValueError naming the path for a store of
the wrong kind).  Axes carry quantity and unit: time t in eta_perp L^4 / E_b for run stores,
t / t_final for sweep points; forces in E_b / L^2; shape panels name their run and final class.
"""
from __future__ import annotations

import json

import h5py
import numpy as np

from .diagnostics import nodes
from .fourier import dft_amplitudes, sine_amplitudes

KINDS = ("shapes", "fourier", "fourier3d", "modes", "forces", "peaks", "classes", "regions", "forcemap",
         "noisemap")
JSON_KINDS = ("noisemap",)      # plots of a JSON file of a bench script, not of a store


class _Figures:
    """The few pyplot calls these plots make, on matplotlib ``Figure`` objects: no pyplot, no global
    figure state and no backend switch, so a notebook user's backend is left as it is."""

    @staticmethod
    def subplots(*args, figsize=None, **kw):
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        return fig, fig.subplots(*args, **kw)

    @staticmethod
    def figure(figsize=None):
        from matplotlib.figure import Figure

        return Figure(figsize=figsize)

    @staticmethod
    def get_cmap(name):
        import matplotlib

        return matplotlib.colormaps[name]

    @staticmethod
    def close(fig):
        """Nothing to release: a Figure not registered with pyplot is freed with its last reference."""


def _plt():
    return _Figures


T_UNIT = r"$\eta_\perp L^4 / E_b$"           # the time unit tau of the model
F_UNIT = r"$E_b / L^2$"                        # the force unit
TIME_LABELS = {"t": f"t ({T_UNIT})", "tau": "t / t_final"}
AXIS_LABELS = {"bu": "Bu", "a": "a (drive asymmetry)", "c": "C (clamp stiffness)",
               "gamma": r"$\gamma = \eta_\parallel / \eta_\perp$", "t_final": f"t_final ({T_UNIT})"}


def _save(fig, png, dpi: int) -> None:
    """Save ``fig`` as the PNG ``png`` atomically (``atomic.writing``: temporary name, fsync, rename)."""
    from .atomic import writing

    with writing(png) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


def _run_store(path, point=None):
    """(t, q, forces) of a run store, or of point ``point`` of a sweep store (t is then tau =
    t / t_final, the sweep's common time axis: ``_time_name`` says which)."""
    with h5py.File(path, "r") as f:
        if "points" in f:
            if point is None:
                raise ValueError(f"{path} is a sweep store; this plot needs a run store or --point I")
            npts = f["points"].shape[0]
            if not 0 <= point < npts:
                raise ValueError(f"--point {point}: the sweep has points 0..{npts - 1}")
            return f["tau"][()], f["q"][point], f["forces"][point]
        if point is not None:
            raise ValueError(f"{path} is a run store; --point applies to sweep stores")
        return f["t"][()], f["q"][()], (f["forces"][()] if "forces" in f else None)


def _class_names(path, point=None) -> list:
    """Final-shape class name of every run of a run store, or of point ``point`` of a sweep store."""
    from .classify import CLASS_CODES

    by_code = {v: k for k, v in CLASS_CODES.items()}
    with h5py.File(path, "r") as f:
        if "class" not in f:
            return []
        cls = f["class"][()] if point is None or "points" not in f else f["class"][point]
    return [by_code.get(int(c), "?") for c in np.atleast_1d(cls)]


def shape_rows(path) -> list:
    """The default rows (point, run) of ``shapes`` for a sweep store: run 0 of every point and, where
    a point has more runs, the first run of every other settled class found there (flip, loop,
    knot order), so a point where loops and knots coexist shows both.  With one run per point:
    run 0 of every point."""
    from .classify import CLASS_CODES

    with h5py.File(path, "r") as f:
        cls = f["class"][()] if "class" in f else np.zeros(f["q"].shape[:2], dtype=np.int64)
    rows = []
    for p in range(cls.shape[0]):
        rows.append((p, 0))
        for c in ("flip", "loop", "knot"):
            hit = np.flatnonzero(cls[p] == CLASS_CODES[c])
            if hit.size and cls[p, 0] != CLASS_CODES[c]:
                rows.append((p, int(hit[0])))
    return rows


def _shape_panels(path, point=None, runs=4, rows=None):
    """(t / t_final (n_times,), q (R, n_times, N+2), labels (R,)) of the rows ``shapes`` draws."""
    with h5py.File(path, "r") as f:
        whole_sweep = "points" in f and point is None
    if whole_sweep:
        rows = shape_rows(path) if rows is None else [tuple(map(int, r)) for r in rows]
        with h5py.File(path, "r") as f:
            axes = json.loads(f["points"].attrs["axes"])
            pts, tau = f["points"][()], f["tau"][()]
            npts, nruns = f["q"].shape[:2]
            for p, r in rows:
                if not (0 <= p < npts and 0 <= r < nruns):
                    raise ValueError(f"row (point {p}, run {r}): the sweep has points 0..{npts - 1}, "
                                     f"runs 0..{nruns - 1}")
            q = np.stack([f["q"][p, r] for p, r in rows])
        labels = []
        for p, r in rows:
            name = _class_names(path, p)
            where = ", ".join(f"{'Bu' if a == 'bu' else a} = {v:.4g}" for a, v in zip(axes, pts[p]))
            labels.append(f"{where}\nrun {r}" + (f": {name[r]}" if name else ""))
        return tau / tau[-1], q, labels
    if rows is not None:
        raise ValueError("rows (point, run) apply to a whole sweep store; give runs for a run store or a point")
    t, q, _ = _run_store(path, point)
    names = _class_names(path, point)
    head = _store_label(path, point)
    n = min(runs, q.shape[0])
    labels = [(f"{head}\n" if head else "") + (f"run {r}: {names[r]}" if names else f"run {r}") for r in range(n)]
    return t / t[-1], q[:n], labels


def shapes(path, png, runs=4, snapshots=6, point=None, rows=None, fourier_column=True):
    """Snapshots as the paper's Fig. 4 draws them: one row per run, ``snapshots`` records evenly
    spread over t / t_final, all shape panels on one common scale (the same x and y limits, equal
    aspect, so sizes compare across rows and times), and a right column with the row's trajectory
    in the Fourier plane (a_1, a_2) (``fourier.curvature_amplitudes``), coloured light blue to
    pink over t / t_final; rows labelled by their point (sweep), run and final class.

    Rows: the first ``runs`` runs of a run store or of sweep point ``point``; for a whole sweep
    store, ``rows`` (a list of (point, run)) or by default ``shape_rows`` (run 0 of every point,
    plus the first run of every other class found at the point).  Returns the Figure."""
    from .fourier import curvature_amplitudes

    tau, q, labels = _shape_panels(path, point, runs, rows)
    plt = _plt()
    nrow = q.shape[0]
    idx = np.linspace(0, len(tau) - 1, snapshots).astype(int)
    ncol = snapshots + (1 if fourier_column else 0)
    fig, axs = plt.subplots(nrow, ncol, figsize=(1.9 * snapshots + (2.6 if fourier_column else 0), 1.9 * nrow),
                            squeeze=False,
                            gridspec_kw={"width_ratios": [1] * snapshots + ([1.35] if fourier_column else [])})
    xy = nodes(q[:, idx])                                    # (R, snapshots, N+1, 2)
    fin = np.isfinite(xy)
    lo = np.array([np.min(xy[..., k][fin[..., k]]) for k in (0, 1)])
    hi = np.array([np.max(xy[..., k][fin[..., k]]) for k in (0, 1)])
    pad = 0.04 * max(hi - lo)
    cmap = plt.get_cmap("cool")
    for r in range(nrow):
        for j, i in enumerate(idx):
            x = xy[r, j]
            ax = axs[r, j]
            ax.plot(x[:, 0], x[:, 1], "-", lw=1.3, color=cmap(tau[i]))
            ax.plot(x[[0, -1], 0], x[[0, -1], 1], "o", ms=2, color="k")
            ax.set_xlim(lo[0] - pad, hi[0] + pad)
            ax.set_ylim(lo[1] - pad, hi[1] + pad)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"t / t_final = {tau[i]:.2g}", fontsize=8)
            if j == 0:
                ax.set_ylabel(labels[r], fontsize=7)
        if fourier_column:
            a = curvature_amplitudes(q[r], 2)
            ax = axs[r, -1]
            ax.plot(a[:, 0], a[:, 1], "-", lw=0.4, color="0.6")
            sc = ax.scatter(a[:, 0], a[:, 1], c=tau, cmap="cool", s=5, vmin=0.0, vmax=1.0)
            ax.tick_params(labelsize=6)
            ax.set_ylabel("$a_2$ (rad)", fontsize=7)
            if r == nrow - 1:
                ax.set_xlabel("$a_1$ (rad)", fontsize=7)
            if r == 0:
                ax.set_title("Fourier plane", fontsize=8)
    # one scale bar for every shape panel: the filament length L
    axs[-1, 0].plot([lo[0], lo[0] + 0.5], [lo[1] - 0.5 * pad] * 2, "-", color="k", lw=2)
    axs[-1, 0].text(lo[0], lo[1] + 0.2 * pad, "0.5 L (every panel)", fontsize=6)
    fig.tight_layout()
    if fourier_column:
        fig.subplots_adjust(right=0.92)
        cax = fig.add_axes([0.94, 0.2, 0.012, 0.6])
        fig.colorbar(sc, cax=cax, label="t / t_final (snapshot and trajectory colour)")
    _save(fig, png, 110)
    return fig


OVERLAY_TAUS = (0.25, 0.5, 0.75, 1.0)     # t / t_final of the shapes ``fourier`` overlays


def fourier(path, png, runs=20, point=None, overlay=True):
    """(a_1, a_2) trajectories (the paper's a_k = |A_k|) of the first ``runs`` runs, each a line
    coloured light blue to magenta over t / t_final (colour bar), starting at the origin; the title
    names the point (Bu) and the final classes.  overlay: for the first run of each final class
    found, its shape at t / t_final in OVERLAY_TAUS drawn small (aspect kept, every overlay at one
    scale) at its (a_1, a_2) point, framed in the class colour.  Returns the Figure."""
    from matplotlib.collections import LineCollection

    t, q, _ = _run_store(path, point)
    tau = t / t[-1]
    plt = _plt()
    q = q[:runs]
    a = dft_amplitudes(q)                            # (runs, n_times, N-1); [..., 0] = paper a_1
    names = _class_names(path, point)[: q.shape[0]]
    fig, ax = plt.subplots(figsize=(6.2, 5))
    cmap = plt.get_cmap("cool")
    for r in range(a.shape[0]):
        pts = a[r, :, :2]
        seg = np.stack([pts[:-1], pts[1:]], axis=1)
        lc = LineCollection(seg, cmap=cmap, norm=None, linewidths=1.0)
        lc.set_array(0.5 * (tau[:-1] + tau[1:]))
        lc.set_clim(0.0, 1.0)
        ax.add_collection(lc)
        ax.plot(pts[-1, 0], pts[-1, 1], "o", ms=3, color=CLASS_COLOURS.get(names[r], "k") if names else "k")
    fin = np.isfinite(a[..., :2])
    x0, x1 = 0.0, max(float(np.max(a[..., 0][fin[..., 0]])), 1e-12)
    y0, y1 = 0.0, max(float(np.max(a[..., 1][fin[..., 1]])), 1e-12)
    ax.set_xlim(x0 - 0.05 * x1, 1.08 * x1)
    ax.set_ylim(y0 - 0.05 * y1, 1.1 * y1)
    if overlay and names:
        w = 0.13 * x1                                 # overlay width in a_1 units, every shape
        hx = w / (1.13 * x1) * 6.2 * 0.75             # inches per unit filament length (about)
        sy = (1.15 * y1) / (5 * 0.8)                  # a_2 units per inch
        firsts = {}
        for r, c in enumerate(names):
            firsts.setdefault(c, r)
        for c, r in firsts.items():
            for tv in OVERLAY_TAUS:
                i = int(np.argmin(np.abs(tau - tv)))
                xy = nodes(q[r, i])
                if not np.all(np.isfinite(xy)):
                    continue
                xy = xy - xy.mean(axis=0)
                ax.plot(a[r, i, 0] + w * xy[:, 0], a[r, i, 1] + hx * sy * xy[:, 1], "-", lw=0.9,
                        color=CLASS_COLOURS.get(c, "k"))
        from matplotlib.lines import Line2D
        ax.legend(handles=[Line2D([], [], color=CLASS_COLOURS.get(c, "k"), label=f"{c} (run {r}): shapes at "
                                  f"t / t_final = {', '.join(f'{v:g}' for v in OVERLAY_TAUS)}")
                           for c, r in firsts.items()], fontsize=6, loc="upper left")
    ax.set_xlabel("$a_1$ (rad)")
    ax.set_ylabel("$a_2$ (rad)")
    counts = ", ".join(f"{names.count(c)} {c}" for c in dict.fromkeys(names)) if names else ""
    label = _store_label(path, point)
    ax.set_title(", ".join(x for x in (label, f"{q.shape[0]} runs", counts) if x), fontsize=9)
    sm = __import__("matplotlib.cm", fromlist=["ScalarMappable"]).ScalarMappable(cmap=cmap)
    sm.set_clim(0.0, 1.0)
    fig.colorbar(sm, ax=ax, label="t / t_final")
    fig.tight_layout()
    _save(fig, png, 130)
    return fig


def fourier3d(path, png, runs=20, point=None):
    """(a_1, a_2, a_3) paper amplitudes along each run, coloured light blue to magenta over
    t / t_final (colour bar), final states marked in their class colour; the title names the point
    and the class counts.  Returns the Figure."""
    t, q, _ = _run_store(path, point)
    tau = t / t[-1]
    plt = _plt()
    a = dft_amplitudes(q[:runs])
    names = _class_names(path, point)[: a.shape[0]]
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    sc = None
    for r in range(a.shape[0]):
        ax.plot(a[r, :, 0], a[r, :, 1], a[r, :, 2], "-", lw=0.4, color="0.7")
        sc = ax.scatter(a[r, :, 0], a[r, :, 1], a[r, :, 2], c=tau, cmap="cool", s=2, vmin=0.0, vmax=1.0)
        if names:
            ax.scatter(*a[r, -1, :3], color=CLASS_COLOURS.get(names[r], "k"), s=12)
    ax.set_xlabel("$a_1$ (rad)")
    ax.set_ylabel("$a_2$ (rad)")
    ax.set_zlabel("$a_3$ (rad)")
    counts = ", ".join(f"{names.count(c)} {c}" for c in dict.fromkeys(names)) if names else ""
    label = _store_label(path, point)
    ax.set_title(", ".join(x for x in (label, f"{a.shape[0]} runs", counts) if x), fontsize=9)
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="t / t_final", shrink=0.7, pad=0.1)
    fig.tight_layout()
    _save(fig, png, 120)
    return fig


PEAK_T_MAX = 0.01      # peak times are taken over t <= min(t_final / 2, PEAK_T_MAX) (the start)


def store_peak_times(path, kmax=20, *, mode="dft", t_max=None, normalise=False):
    """(k, T_k, t_final) of a run store: ``fourier.mean_peak_times`` over its runs, over
    t <= t_max (default min(t_final / 2, PEAK_T_MAX)); normalise: T_k in units of t_final."""
    from .fourier import mean_peak_times

    t, q, _ = _run_store(path)
    tf = float(t[-1])
    t_max = min(0.5 * tf, PEAK_T_MAX) if t_max is None else t_max
    k, tk = mean_peak_times(t, q, kmax, mode=mode, t_max=t_max)
    return k, (tk / tf if normalise else tk), tf


def store_peak_fit(path, k_fit=tuple(range(4, 13)), kmax=20, **kw):
    """The fit T_k = T0 exp(-beta k^(1/4)) (``fourier.fit_peak_law``) over the modes k_fit of a run
    store's mean peak times (``store_peak_times``, keywords passed on)."""
    from .fourier import fit_peak_law

    k, tk, _ = store_peak_times(path, kmax, **kw)
    kf = np.asarray([j for j in k_fit if j <= k[-1]])
    if kf.size < 3:
        raise ValueError(f"{path}: the store carries too few modes for the peak-time fit over {list(k_fit)}")
    return fit_peak_law(kf, tk[kf - 1])


def peaks(path, png, k_fit=tuple(range(4, 13)), kmax=20):
    """Peak-time collapse: the time T_k of the maximum of a_k during the start (t <= min(t_final/2,
    0.01)), mean over the store's runs, against k^(1/4) on a log axis, with the fit over k_fit."""
    k, tk, _ = store_peak_times(path, kmax)
    fit = store_peak_fit(path, k_fit, kmax)
    kf = np.asarray([j for j in k_fit if j <= k[-1]])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.semilogy(k ** 0.25, tk, "o", ms=4, label="mean peak time $T_k$")
    ax.semilogy(kf ** 0.25, fit.T0 * np.exp(-fit.beta * kf ** 0.25), "-",
                label=f"$T_0 e^{{-\\beta k^{{1/4}}}}$, $\\beta$ = {fit.beta:.2f} $\\pm$ {fit.beta_err:.2f}")
    ax.set_xlabel("$k^{1/4}$")
    ax.set_ylabel(f"$T_k$ ({T_UNIT})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, png, 120)
    plt.close(fig)


def peak_collapse(paths, png, k_fit=tuple(range(4, 13)), kmax=20, **kw):
    """The paper's Fig. 6 (right): [ln(1/T_k)]^4 against k (``fourier.collapse_ordinate``) for several
    run stores (one per Bu), T_k the mean peak time of a_k in the time unit eta_perp L^4 / E_b,
    with each store's fit T_k = T0 exp(-beta k^(1/4)) over k_fit drawn as (beta k^(1/4) - ln T0)^4
    and its beta in the legend; the fitted modes are filled markers.  Keywords go to
    ``store_peak_times``.  Returns {path: PeakLawFit}."""
    from .fourier import collapse_ordinate

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    fits = {}
    for i, path in enumerate(paths):
        k, tk, _ = store_peak_times(path, kmax, **kw)
        fit = store_peak_fit(path, k_fit, kmax, **kw)
        fits[str(path)] = fit
        col = f"C{i}"
        kf = np.asarray([j for j in k_fit if j <= k[-1]])
        y = collapse_ordinate(tk)
        ax.plot(k, y, "o", ms=3, mfc="none", color=col)
        ax.plot(kf, y[kf - 1], "o", ms=4, color=col,
                label=f"{_store_label(path) or path}: $\\beta$ = {fit.beta:.2f} $\\pm$ {fit.beta_err:.2f}")
        kk = np.linspace(kf[0], kf[-1], 50)
        ax.plot(kk, (fit.beta * kk ** 0.25 - np.log(fit.T0)) ** 4, "-", lw=0.8, color=col)
    ax.set_xlabel("mode k")
    ax.set_ylabel(r"$[\ln(1/T^k_{\max})]^4$  ($T$ in " + T_UNIT + ")")
    ax.set_title(f"peak times of $a_k$, fit over k = {k_fit[0]}..{k_fit[-1]} (lines)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, png, 130)
    return fits


def _store_label(path, point=None) -> str:
    """"Bu = ..." (and the other sweep axes) of a run store's scene or of a sweep store's point."""
    with h5py.File(path, "r") as f:
        if "points" in f and point is not None:
            axes = json.loads(f["points"].attrs["axes"])
            return ", ".join(f"{'Bu' if a == 'bu' else a} = {v:.4g}" for a, v in zip(axes, f["points"][point]))
        if "scene" in f and "bu" in f["scene"].attrs:
            return f"Bu = {float(f['scene'].attrs['bu']):.4g}"
    return ""


def modes(path, png, run=0, kmax=20, point=None, amplitude="dft", snapshots=6):
    """Fig. 6 heatmaps of one run: the paper's curvature amplitudes a_k = |A_k| (amplitude "dft",
    ``fourier.curvature_amplitudes``, k = 1..kmax) or the sine-mode |b_k| (amplitude "sine",
    ``fourier.sine_amplitudes``) against linear and log time, white low to dark red high, with a
    colour bar (radians) and the run's Bu in the title.  Sweep points plot against t / t_final.
    snapshots: a bottom row of that many early shapes of the run (the paper's), at times spaced in
    log t over the start (t <= min(t_final / 2, PEAK_T_MAX); t / t_final <= 0.5 for a sweep point),
    from the first record whose lateral extent reaches 1e-3 of the largest in that window, each
    with its own y scale (exaggerated, ticks give it); 0: the heatmaps alone."""
    from .fourier import curvature_amplitudes

    if amplitude not in ("dft", "sine"):
        raise ValueError(f"amplitude must be 'dft' (a_k = |A_k|) or 'sine' (|b_k|), got {amplitude!r}")
    t, q, _ = _run_store(path, point)
    t = t[run] if np.ndim(t) == 2 else t
    kmax = min(kmax, q.shape[-1] - 3)
    amp = curvature_amplitudes(q[run], kmax) if amplitude == "dft" else np.abs(sine_amplitudes(q[run], kmax))
    name = "$a_k = |A_k|$" if amplitude == "dft" else "$|b_k|$ (sine modes)"
    tname = TIME_LABELS["tau" if point is not None else "t"]
    plt = _plt()
    fig = plt.figure(figsize=(11, 5.8) if snapshots else (11, 3.8))
    gs = fig.add_gridspec(2 if snapshots else 1, 2 * max(snapshots, 1),
                          height_ratios=[3.8, 1.5] if snapshots else [1])
    axs = [fig.add_subplot(gs[0, :max(snapshots, 1)]), fig.add_subplot(gs[0, max(snapshots, 1):])]
    k = np.arange(1, kmax + 1)
    for ax, sl, log in ((axs[0], slice(None), False), (axs[1], slice(1, None), True)):
        m = ax.pcolormesh(t[sl], k, amp[sl].T, cmap="Reds", shading="nearest")
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(tname + (" (log)" if log else ""))
        ax.set_ylabel("mode k")
        fig.colorbar(m, ax=ax, label=name + " (rad)")
    if snapshots:                      # the paper's bottom row: early shapes, y exaggerated
        t_hi = min(0.5 * t[-1], PEAK_T_MAX) if point is None else 0.5
        keep = np.flatnonzero((t > 0) & (t <= t_hi))
        if keep.size == 0:
            keep = np.arange(1, len(t))
        dy = np.nanmax(np.abs(nodes(q[run, keep])[..., 1]), axis=-1)          # lateral extent
        seen = keep[dy >= 1e-3 * np.nanmax(dy)] if np.nanmax(dy) > 0 else keep
        when = np.geomspace(t[seen[0]], t[seen[-1]], snapshots)
        idx = [int(seen[np.argmin(np.abs(np.log(t[seen] / w)))]) for w in when]
        xy = nodes(q[run, idx])
        for j, i in enumerate(idx):
            ax = fig.add_subplot(gs[1, 2 * j:2 * j + 2])
            y = xy[j, :, 1] - xy[j, 0, 1]
            ymax = max(float(np.nanmax(np.abs(y))), 1e-300)
            ax.plot(xy[j, :, 0], y, "-", lw=1.2, color="tab:red")
            ax.set_ylim(-1.15 * ymax, 1.15 * ymax)
            ax.set_xticks([])
            ax.set_yticks([-ymax, 0, ymax], [f"{-ymax:.1g}", "0", f"{ymax:.1g}"])
            ax.tick_params(labelsize=6)
            ax.set_title(f"t = {t[i]:.2g}", fontsize=7)
            if j == 0:
                ax.set_ylabel("y (L), own scale", fontsize=7)
    label = _store_label(path, point)
    fig.suptitle(f"{name} of run {run}" + (f", {label}" if label else "")
                 + (", early shapes below (y axis exaggerated)" if snapshots else ""), fontsize=10)
    fig.tight_layout()
    _save(fig, png, 120)
    return fig


def forces(path, png, runs=8, point=None):
    t, _, f = _run_store(path, point)
    if f is None:
        raise ValueError(f"{path} holds no forces (output.forces = false)")
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.2))
    names = _class_names(path, point)
    for r in range(min(runs, f.shape[0])):
        label = f"run {r}: {names[r]}" if names else f"run {r}"
        axs[0].plot(t[1:], f[r, 1:, 0], lw=0.8, label=label)
        axs[1].plot(t[1:], f[r, 1:, 1], lw=0.8)
    axs[0].set_ylabel(f"$f_{{0x}}$ ({F_UNIT})")
    axs[1].set_ylabel(f"$f_{{0y}}$ ({F_UNIT})")
    axs[0].legend(fontsize=6)
    for ax in axs:
        ax.set_xlabel(TIME_LABELS["tau" if point is not None else "t"])
    fig.tight_layout()
    _save(fig, png, 120)
    return fig


CLASS_COLOURS = {"flip": "tab:blue", "loop": "tab:red", "knot": "tab:green", "unsettled": "0.5",
                 "pseudo_knot": "tab:orange", "true_knot": "tab:purple"}   # one colour per class, every plot


SPARSE_POINTS = 12     # below this many points along the axis, class fractions are markers with error bars


def classes(path, png):
    """Class frequencies (95 % Wilson intervals) against the first axis of a sweep store: the planar
    classes, or for a 3D store (/quaternions) flip / loop / pseudo_knot / true_knot / unsettled.
    Fewer than SPARSE_POINTS points: markers with error bars, nothing drawn between points (a line
    would claim values where none were computed); more: lines and bands.  Returns the Figure."""
    from .classify import CLASS_CODES, store_class_names
    from .stats import class_frequencies

    with h5py.File(path, "r") as f:
        pts = f["points"][()]
        axes = json.loads(f["points"].attrs["axes"])
        cls = f["class"][()]
        shown = store_class_names(f)
    fr = class_frequencies(cls, n_classes=max(CLASS_CODES.values()) + 1)
    plt = _plt()
    x = pts[:, 0]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    sparse = len(np.unique(x)) < SPARSE_POINTS
    for c in shown:
        j = CLASS_CODES[c]
        y = fr.fractions[:, j]
        if sparse:
            ax.errorbar(x, y, yerr=[y - fr.low[:, j], fr.high[:, j] - y], fmt="o", ms=4, capsize=3,
                        color=CLASS_COLOURS[c], label=c)
        else:
            ax.plot(x, y, "o-", ms=3, color=CLASS_COLOURS[c], label=c)
            ax.fill_between(x, fr.low[:, j], fr.high[:, j], color=CLASS_COLOURS[c], alpha=0.2)
    if np.all(x > 0) and x.max() / x.min() > 20:
        ax.set_xscale("log")
    ax.set_xlabel(AXIS_LABELS.get(axes[0], axes[0]))
    ax.set_ylabel("fraction of runs (95 % Wilson)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, png, 130)
    return fig


REGION_P_MIN = 0.02       # a class is "present" at a point when at least 2 % of its settled runs have it


def region_labels(fractions: np.ndarray, names, p_min: float = REGION_P_MIN, unsettled=None) -> np.ndarray:
    """(points,) labels such as 'flip', 'flip+loop', 'loop+knot': the classes (unsettled excluded)
    whose fraction is at least p_min.  fractions: (points, n_classes) among settled runs;
    unsettled: (points,) fraction of all runs that are unsettled: above one half the point is
    labelled 'mostly unsettled' (too few settled runs to say which classes are present)."""
    labels = []
    for i, row in enumerate(fractions):
        present = [n for n, f in zip(names, row) if n != "unsettled" and np.isfinite(f) and f >= p_min]
        label = "+".join(present) if present else "none"
        if unsettled is not None and unsettled[i] > 0.5:
            label = "mostly unsettled"
        labels.append(label)
    return np.array(labels)


def regions(path, png, p_min: float = REGION_P_MIN):
    """Region map over (Bu, a): the set of coexisting classes at each sweep point (paper Fig. 6
    right).  Needs a sweep with exactly the axes bu and a."""
    from .classify import CLASS_NAMES
    from .stats import class_frequencies

    with h5py.File(path, "r") as f:
        if "points" not in f:
            raise ValueError(f"{path} is a run store; the region map needs a sweep store")
        pts = f["points"][()]
        axes = json.loads(f["points"].attrs["axes"])
        cls = f["class"][()]
    if sorted(axes) != ["a", "bu"]:
        raise ValueError(f"the region map needs a sweep over exactly (bu, a); this one has axes {axes}")
    counts = class_frequencies(cls, n_classes=len(CLASS_NAMES)).counts
    regions_map(pts[:, axes.index("bu")], pts[:, axes.index("a")], counts, png, p_min)


def regions_map(bu, a, counts, png, p_min: float = REGION_P_MIN):
    """The region map of ``regions`` from per-point class counts: bu, a (P,); counts (P, classes)
    in ``classify.CLASS_NAMES`` order (a store's, or a ``studies/phase_summary.py`` JSON's)."""
    from .classify import CLASS_CODES, CLASS_NAMES
    from .stats import frequencies_from_counts

    u = CLASS_CODES["unsettled"]
    fr = frequencies_from_counts(np.asarray(counts), exclude=(u,))
    uns = fr.counts[:, u] / np.maximum(fr.counts.sum(axis=1), 1)
    lab = region_labels(fr.fractions, CLASS_NAMES, p_min, uns)
    bu, a = np.asarray(bu, dtype=float), np.asarray(a, dtype=float)
    ub, ua = np.unique(bu), np.unique(a)
    kinds = sorted(set(lab), key=lambda s: (s.count("+"), s))
    grid = np.full((ua.size, ub.size), np.nan)
    for lb, b, aa in zip(lab, bu, a):
        grid[np.searchsorted(ua, aa), np.searchsorted(ub, b)] = kinds.index(lb)
    plt = _plt()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch
    palette = {**CLASS_COLOURS, "flip+loop": "tab:purple", "loop+knot": "tab:olive", "flip+knot": "tab:cyan",
               "flip+loop+knot": "k", "none": "0.8", "mostly unsettled": "0.5"}
    cols = [palette.get(k, "0.5") for k in kinds]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.pcolormesh(ub, ua, grid, cmap=ListedColormap(cols), vmin=-0.5, vmax=len(kinds) - 0.5, shading="nearest")
    ax.set_xscale("log")
    ax.set_xlabel("Bu")
    ax.set_ylabel("a")
    ax.legend(handles=[Patch(color=c, label=k) for k, c in zip(kinds, cols)], fontsize=7,
              loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(f"classes present (>= {100 * p_min:g} % of settled runs)", fontsize=9)
    fig.tight_layout()
    _save(fig, png, 130)
    plt.close(fig)


def forcemap(path, png, run=0):
    """sgn(f)|f|^(1/2) of f_0x (top) and f_0y (bottom) over (t / t_final, Bu), one column per value
    of the other sweep axes (e.g. the clamp C), run ``run`` of each point.  Needs a 'bu' axis."""
    with h5py.File(path, "r") as f:
        pts = f["points"][()]
        axes = json.loads(f["points"].attrs["axes"])
        tau = f["tau"][()]
        fo = f["forces"][:, run]                    # (P, n_times, 4)
    if "bu" not in axes:
        raise ValueError(f"{path}: a force map needs a 'bu' axis, the sweep has {axes}")
    ib = axes.index("bu")
    others = [i for i in range(len(axes)) if i != ib]
    keys = sorted({tuple(p[others]) for p in pts})
    plt = _plt()
    fig, axs = plt.subplots(2, len(keys), figsize=(4.2 * len(keys), 6), squeeze=False)
    for col, key in enumerate(keys):
        sel = np.flatnonzero([tuple(p[others]) == key for p in pts])
        sel = sel[np.argsort(pts[sel, ib])]
        label = ", ".join(f"{axes[i]} = {v:g}" for i, v in zip(others, key))
        for row, (comp, name) in enumerate(((0, "f_{0x}"), (1, "f_{0y}"))):
            ax = axs[row, col]
            v = fo[sel, 1:, comp]
            m = ax.pcolormesh(tau[1:], pts[sel, ib], np.sign(v) * np.sqrt(np.abs(v)), cmap="coolwarm",
                              shading="nearest")
            ax.set_yscale("log")
            ax.set_xlabel("t / t_final")
            ax.set_ylabel("Bu")
            ax.set_title(f"sgn(${name}$) |${name}$|$^{{1/2}}$  {label}", fontsize=8)
            fig.colorbar(m, ax=ax, label=f"(${name}$ in {F_UNIT})$^{{1/2}}$")
    fig.tight_layout()
    _save(fig, png, 110)
    plt.close(fig)


def noisemap(path, png):
    """Loop (solid) and knot (dashed) fractions with 95 % Wilson bands against Bu, one colour per
    initial noise variance, from the (Bu, noise) map JSON of ``studies/noise_map.py``."""
    with open(path) as f:
        rows = json.load(f)["rows"]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8.5, 3.8))
    variances = sorted({r["noise_variance"] for r in rows})
    cmap = plt.get_cmap("viridis")
    for i, v in enumerate(variances):
        rs = sorted((r for r in rows if r["noise_variance"] == v), key=lambda r: r["bu"])
        bu = np.array([r["bu"] for r in rs])
        col = cmap(i / max(1, len(variances) - 1))
        for cls, style, key in (("loop", "o-", "loop_ci95"), ("knot", "s--", "knot_ci95")):
            frac = np.array([r["counts"][cls] / r["runs"] for r in rs])
            if cls == "knot" and not np.any(frac > 0):
                continue
            lo, hi = np.array([r[key] for r in rs]).T
            ax.plot(bu, frac, style, ms=3, color=col, label=f"{cls}, variance {v:g}")
            ax.fill_between(bu, lo, hi, color=col, alpha=0.15)
    ax.set_xscale("log")
    ax.set_xlabel("Bu")
    ax.set_ylabel("fraction of runs (95 % Wilson)")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    _save(fig, png, 130)
    plt.close(fig)


RUN_KINDS = ("shapes", "fourier", "fourier3d", "modes", "forces")      # also take --point of a sweep
ANIMATIONS = ("movie",)                        # ``movie.movie``: GIF or MP4, not PNG
ALL_KINDS = KINDS + ANIMATIONS
NEEDS = {"shapes": ("run", "sweep", "point"), "fourier": ("run", "point"), "fourier3d": ("run", "point"),
         "modes": ("run", "point"), "forces": ("run", "point"), "peaks": ("run",), "movie": ("run", "point"),
         "classes": ("sweep",), "regions": ("sweep",), "forcemap": ("sweep",)}
PLANAR = ("shapes", "fourier", "fourier3d", "modes", "forces", "peaks", "regions")   # need /q


def check_store(kind: str, path, point=None) -> None:
    """One clear ValueError naming the path when ``path`` is not a store that plot ``kind`` draws:
    a run store, a sweep store, or a sweep store with --point (``NEEDS``); a planar store (/q)
    for the plots of ``PLANAR``."""
    with h5py.File(path, "r") as f:
        sweep, planar = "points" in f, "q" in f
        has_forces = "forces" in f
    have = "sweep store" if sweep else "run store"
    ok = NEEDS[kind]
    if sweep and point is None and "sweep" not in ok:
        want = "a run store" + (" (or a sweep store with --point I)" if "point" in ok else "")
        raise ValueError(f"plot {kind}: {path} is a {have}; this plot needs {want}")
    if not sweep and "run" not in ok:
        raise ValueError(f"plot {kind}: {path} is a {have}; this plot needs a sweep store")
    if point is not None and not sweep:
        raise ValueError(f"plot {kind}: {path} is a run store; --point applies to sweep stores")
    if point is not None and "point" not in ok:
        raise ValueError(f"plot {kind}: --point applies to the plots {', '.join(k for k in NEEDS if 'point' in NEEDS[k])}")
    if kind in PLANAR and not planar:
        raise ValueError(f"plot {kind}: {path} is a 3D store (no /q); this plot needs a planar store")
    if kind in ("forces", "forcemap") and not has_forces:
        raise ValueError(f"plot {kind}: {path} holds no /forces (output.forces = false)")


def plot(kind: str, store, png, point: int | None = None, run: int | None = None) -> None:
    """Draw plot ``kind`` of ``store`` into ``png`` (a GIF or MP4 for ``movie``), after
    ``check_store``; point: a sweep point for the run plots; run: the run of a movie (default 0)."""
    if kind not in ALL_KINDS:
        raise ValueError(f"unknown plot {kind!r}; choose one of {', '.join(ALL_KINDS)}")
    if run is not None and kind != "movie":
        raise ValueError("--run applies to plot movie")
    if kind not in JSON_KINDS:
        check_store(kind, store, point)
    if kind == "movie":
        from .movie import movie
        movie(store, png, run=0 if run is None else run, point=point)
    elif kind in RUN_KINDS:
        globals()[kind](store, png, point=point)
    else:
        globals()[kind](store, png)
