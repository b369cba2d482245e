"""Figures from stores (matplotlib, Agg backend): the paper's panels.

Run stores (``warp-filament run``): ``shapes`` (snapshots), ``fourier`` (the (a_1, a_2) paper
amplitudes along each run), ``modes`` (heatmaps of |b_k| over linear and log time), ``forces``
(f_0x, f_0y against t).  Sweep stores (``warp-filament sweep``): ``classes`` (class fractions with
Wilson intervals against the first axis) and ``forcemap`` (sgn(f)|f|^(1/2) over (t, Bu), run 0).
"""
from __future__ import annotations

import json

import h5py
import numpy as np

from .diagnostics import nodes
from .fourier import dft_amplitudes, sine_amplitudes

KINDS = ("shapes", "fourier", "modes", "forces", "classes", "forcemap")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _run_store(path):
    with h5py.File(path, "r") as f:
        if "points" in f:
            raise ValueError(f"{path} is a sweep store; this plot needs a run store")
        return f["t"][()], f["q"][()], (f["forces"][()] if "forces" in f else None)


def shapes(path, png, runs=4, snapshots=6):
    t, q, _ = _run_store(path)
    plt = _plt()
    runs = min(runs, q.shape[0])
    idx = np.linspace(0, len(t) - 1, snapshots).astype(int)
    fig, axs = plt.subplots(runs, snapshots, figsize=(2 * snapshots, 2 * runs), squeeze=False)
    for r in range(runs):
        for j, i in enumerate(idx):
            x = nodes(q[r, i])
            ax = axs[r, j]
            ax.plot(x[:, 0], x[:, 1], "-", lw=1.2)
            ax.plot(x[[0, -1], 0], x[[0, -1], 1], "o", ms=2, color="k")
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"t = {t[i]:.3g}", fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def fourier(path, png, runs=20):
    t, q, _ = _run_store(path)
    plt = _plt()
    a = dft_amplitudes(q[:runs])                     # (runs, n_times, N-1); [..., 0] = paper a_1
    fig, ax = plt.subplots(figsize=(4.5, 4))
    for r in range(a.shape[0]):
        ax.scatter(a[r, :, 0], a[r, :, 1], c=t / t[-1], cmap="cool", s=4)
        ax.plot(a[r, :, 0], a[r, :, 1], "-", lw=0.4, color="0.6")
    ax.set_xlabel("$a_1$")
    ax.set_ylabel("$a_2$")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def modes(path, png, run=0, kmax=20):
    t, q, _ = _run_store(path)
    plt = _plt()
    b = np.abs(sine_amplitudes(q[run], kmax))        # (n_times, kmax)
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
    k = np.arange(1, kmax + 1)
    axs[0].pcolormesh(t, k, b.T, cmap="Reds", shading="nearest")
    axs[0].set_xlabel("t")
    axs[1].pcolormesh(t[1:], k, b[1:].T, cmap="Reds", shading="nearest")
    axs[1].set_xscale("log")
    axs[1].set_xlabel("t (log)")
    for ax in axs:
        ax.set_ylabel("mode k")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def forces(path, png, runs=8):
    t, _, f = _run_store(path)
    if f is None:
        raise ValueError(f"{path} holds no forces (output.forces = false)")
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.2))
    for r in range(min(runs, f.shape[0])):
        axs[0].plot(t[1:], f[r, 1:, 0], lw=0.8)
        axs[1].plot(t[1:], f[r, 1:, 1], lw=0.8)
    axs[0].set_ylabel("$f_{0x}$")
    axs[1].set_ylabel("$f_{0y}$")
    for ax in axs:
        ax.set_xlabel("t")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def classes(path, png):
    from .classify import CLASS_NAMES
    from .stats import class_frequencies

    with h5py.File(path, "r") as f:
        pts = f["points"][()]
        axes = json.loads(f["points"].attrs["axes"])
        cls = f["class"][()]
    fr = class_frequencies(cls, n_classes=len(CLASS_NAMES))
    plt = _plt()
    x = pts[:, 0]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for j, (c, col) in enumerate(zip(CLASS_NAMES, ("tab:blue", "tab:red", "tab:green", "0.5"))):
        ax.plot(x, fr.fractions[:, j], "o-", ms=3, color=col, label=c)
        ax.fill_between(x, fr.low[:, j], fr.high[:, j], color=col, alpha=0.2)
    if np.all(x > 0) and x.max() / x.min() > 20:
        ax.set_xscale("log")
    ax.set_xlabel(axes[0])
    ax.set_ylabel("fraction of runs (95 % Wilson)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=130)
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
            fig.colorbar(m, ax=ax)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def plot(kind: str, store, png) -> None:
    if kind not in KINDS:
        raise ValueError(f"unknown plot {kind!r}; choose one of {', '.join(KINDS)}")
    globals()[kind](store, png)
