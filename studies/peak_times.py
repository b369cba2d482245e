"""Peak times of the curvature modes during the early transient and the paper's fit
T_k = T0 exp(-beta k^(1/4)) over k = 4..12, for several Bu (paper Fig. 5 right).

    python studies/peak_times.py [--bu 0.1 1 10 100 1000] [--runs 8] [--device cpu] [--json out/peak_times.json]

Amplitudes are the paper's a_k = |A_k| (DFT of alpha_2..alpha_N, a_1 the zero-frequency term);
records are spaced in log time over the start (output.log_times).  T_k is the time of the maximum
of a_k over t <= min(t_final / 2, 0.01 tau), averaged over runs; the fit's standard errors come from the
regression.  The paper reports (beta, T0) = (10.8, 3.9e2), (10.6, 2.8e2), (11.1, 7.4e2),
(9.5, 4.6e1), (8.4, 6.2) for Bu = 0.1, 1, 10, 100, 1000.
Feeds docs/results.md ("Mode peak times").
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

from warp_filament import Scene, run
from warp_filament.fourier import dft_amplitudes, fit_peak_law, peak_times

PAPER = {0.1: (10.8, 3.9e2), 1.0: (10.6, 2.8e2), 10.0: (11.1, 7.4e2), 100.0: (9.5, 4.6e1), 1000.0: (8.4, 6.2)}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[0.1, 1.0, 10.0, 100.0, 1000.0])
    p.add_argument("--runs", type=int, default=8)
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    wp.config.quiet = True
    out = []
    k = np.arange(4, 13)
    for bu in args.bu:
        r = run(Scene(bu=bu, runs=args.runs, output_times=101, output_log_times=300), device=args.device)
        ok = r.status == 0
        t = r.t[0]
        tk = []
        for i in np.flatnonzero(ok):
            a = dft_amplitudes(r.q[i])                      # (n_times, N-1), [:, k-1] = a_k
            tk.append(peak_times(t, a[:, k - 1], t_max=min(0.5 * t[-1], 0.01)))
        tk = np.mean(np.array(tk), axis=0)
        fit = fit_peak_law(k, tk)
        row = dict(bu=bu, runs=int(ok.sum()), k=k.tolist(), T_k=tk.tolist(), beta=fit.beta, beta_err=fit.beta_err,
                   T0=fit.T0, T0_err=fit.T0_err, paper=PAPER.get(bu))
        out.append(row)
        print(f"Bu {bu:g}: beta = {fit.beta:.2f} +- {fit.beta_err:.2f}, T0 = {fit.T0:.3g} +- {fit.T0_err:.2g}"
              f"  (paper: {PAPER.get(bu)})  T_4..T_12 = {np.array2string(tk, precision=2)}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
