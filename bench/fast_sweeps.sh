#!/usr/bin/env bash
# The fast copies of the two Fig. 6 sweep files: integrator.newton_test = ${FAST_TEST:-carried} and
# solve_precision = "float32" added under the scheme line.  Written as DIR/NAME_fast.toml; used by
# gpu_session.sh (part fig6fast) and aot_cache.sh (the same kernels, ahead of time).
#   usage: bash bench/fast_sweeps.sh DIR
set -eu
for f in paper_fig6_left paper_fig6_right_full; do
  sed "s/^scheme = \"bdf3\"/scheme = \"bdf3\"\nnewton_test = \"${FAST_TEST:-carried}\"\nsolve_precision = \"float32\"/" \
      sweeps/$f.toml > "$1/${f}_fast.toml"
done
