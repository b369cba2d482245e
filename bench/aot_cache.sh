#!/usr/bin/env bash
# Prepare, on a machine without a GPU, the CUDA kernel cache that bench/gpu_session.sh loads on the
# GPU machine instead of compiling each kernel variant there (25-35 s per module).  Runs the CPU
# version of the named GPU parts at toy sizes with WARP_FILAMENT_AOT_ARCH set (engine.precompile,
# engine3d.precompile3d), so the variants are exactly those the parts build, and packs .device/aot.tar.xz.
#   usage: bash bench/aot_cache.sh [ARCH [PARTS]]      (90: H100 / H200; PARTS as in gpu_session.sh)
#   session 3: bash bench/aot_cache.sh 90 "fig6both treeab onchip6 lean thr3d fig6_3d"
#   session 10: bash bench/aot_cache.sh 90 "slimtiny slimfig6 fig6fast"
#   2026-12-21 (pm): bash bench/aot_cache.sh 90 "pipeab slimtiny slimfig6 fig6fast"
#   2026-12-21 (eve): bash bench/aot_cache.sh 90 "pipe32 final12 stallncu fig6both slimtiny", then "warpscale", "unrollab", "final12min", "mid"
#   session 16: bash bench/aot_cache.sh 90 "final12 fig6both rotab mid", then AOT_KEEP=1 ... "fig6ct boundncu"
#   session 5: bash bench/aot_cache.sh 90 "s32 lean32n treeab2 fig6both treeab onchip6 lean thr3d fig6_3d"
set -eu
export WARP_FILAMENT_AOT_ARCH=${1:-90}
export WARP_FILAMENT_AOT_DIR=$PWD/.aotcache
export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}   # this tree, not an installed copy
. "$(dirname "$0")/table_solvers.sh"          # TABLE_S64, TABLE_S32
PARTS=${2:-"thr demo fig6 effects wp stat stab"}
[ -n "${AOT_KEEP:-}" ] || rm -rf "$WARP_FILAMENT_AOT_DIR"   # AOT_KEEP=1: add to the tree
b() { python3 -m warp_filament.cli bench --device cpu --runs 8 --steps 20 "$@" > /dev/null; }
toy() {   # toy copy of sweep file $1 (2 Bu values, 1 run each, 300 steps) run on the CPU
  sed -e 's/^runs_per_point = .*/runs_per_point = 1/' -e 's/^bu = .*/bu = [1.0, 10.0]/' -e 's/^a = {.*/a = [0.0, 0.5]/' \
      -e 's/^scheme = "bdf3"/scheme = "bdf3"\nsteps = 300/' "$1" > /tmp/aot_toy.toml
  rm -rf /tmp/aot_toy && python3 -m warp_filament.cli sweep /tmp/aot_toy.toml --out /tmp/aot_toy --device cpu > /dev/null 2>&1 || true
}
for part in $PARTS; do
  echo "aot part $part $(date +%T)"
  case $part in
    thr)  b --solver chain chain-unfused dense
          b --solver chain chain-unfused dense --precision float32
          b --solver chain --n 10 100 200 ;;
    demo) python3 -m warp_filament.cli run sweeps/demo.toml --out /tmp/aot_demo.h5 --device cpu --overwrite > /dev/null ;;
    fig6) toy sweeps/paper_fig6_left.toml ;;
    fig6both) toy sweeps/paper_fig6_left.toml; toy sweeps/paper_fig6_right_full.toml ;;
    fig6_3d) toy sweeps/paper_fig6_left_3d.toml ;;
    effects) python3 bench/effects_cost.py --runs 2 --steps 20 --repeat 1 > /dev/null ;;
    wp)   python3 bench/work_precision.py --bu 10 --clamp 0 100 --batch 1 --no-scipy --refs out/wp_refs.npz \
              --csv /tmp/aot_wp.csv --png /tmp/aot_wp.png > /dev/null ;;
    stat) python3 bench/statistics_accuracy.py --bu 10 --runs 2 --steps 2000 --fp32-steps 2000 > /dev/null ;;
    stab) python3 -m pytest -q -x tests/test_stability.py tests/test_physics.py -k "not cuda" > /dev/null
          python3 bench/stability.py --device cpu --no-scan --no-n200 --out /tmp/aot_stab.md > /dev/null ;;
    treeab) [ -d .device/old ] && python3 bench/tree_ab.py .device/old . --device cpu --solver chain-fused chain \
              --precision float64 float32 --runs 8 --steps 20 --reps 1 > /dev/null ;;
    treeab2) [ -d .device/old ] && python3 bench/tree_ab.py .device/old . --device cpu \
              --solver chain-onchip chain-onchip-nr chain-onchip-leangt --precision float64 --runs 8 --steps 20 --reps 1 > /dev/null ;;
    onchip6) python3 bench/onchip_fig6.py --device cpu --runs 1 --variants global auto onchip onchip-nr leangt > /dev/null ;;
    lean) b --solver chain-fused chain-onchip chain-onchip-nr chain-onchip-leangt --n 10 30 100 200
          b --solver chain-fused chain-onchip chain-onchip-nr chain-onchip-leangt --precision float32 ;;
    s32)  b --solver chain-fused chain-onchip-nr chain-onchip-s32 chain-onchip-leangt chain-onchip-leangt-s32 --n 10 30 100
          python3 bench/onchip_fig6.py --device cpu --runs 1 --variants global auto s32 leangt-s32 global-rt leangt-s32-rt > /dev/null ;;
    thin512) b --solver chain-onchip-thingt-s32 chain-onchip-thingt --block-dim 384 448 512
          b --solver chain-onchip-thingt --block-dim 384 448 512 --precision float32 ;;
    slim) S="chain-fused chain-onchip-leangt chain-onchip-leangt-s32 chain-onchip-slimgt chain-onchip-slimgt-s32 chain-onchip-thingt chain-onchip-thingt-s32"
          b --solver $S --n 30 10 100
          b --solver chain-onchip-slimgt-s32 chain-onchip-thingt-s32 --block-dim 256 320
          b --solver chain-fused chain-onchip-nr chain-onchip-leangt chain-onchip-slimgt chain-onchip-thingt --precision float32
          python3 bench/onchip_fig6.py --device cpu --runs 1 --variants global auto slimgt-s32-rt > /dev/null ;;
    slimtiny) b --solver chain-fused chain-onchip-leangt-s32 chain-onchip-slimgt-s32 chain-onchip-thingt-s32
          b --solver chain-onchip-thingt-s32 --block-dim 384 512
          b --solver chain-fused chain-onchip-slimgt chain-onchip-thingt --precision float32 ;;
    headab) T="python3 bench/tree_ab.py ${HEAD_A:-.device/head3} . --device cpu --runs 8 --steps 20 --reps 1 --newton-test carried update"
          $T --solver chain-fused chain-onchip-midgt-s32 chain-onchip-nr --precision float64 > /dev/null
          $T --solver chain-fused chain-onchip-midgt chain-onchip-nr --precision float32 > /dev/null ;;
    rotab) T="python3 bench/tree_ab.py ${ROT_A:-.device/head4} ${ROT_B:-.} --device cpu --runs 8 --steps 20 --reps 1 --newton-test carried"
          $T --solver chain-fused chain-onchip-midgt-s32 chain-onchip-leangt-s32 chain-onchip-midgt --precision float64 > /dev/null
          $T --solver chain-onchip-midgt chain-onchip-slimgt chain-onchip-thingt --precision float32 > /dev/null ;;
    unrollab) T="python3 bench/tree_ab.py ${UNROLL_A:-.device/head2} ${UNROLL_B:-.} --device cpu --runs 8 --steps 20 --reps 1 --newton-test carried"
          $T --solver chain-onchip-nr chain-onchip-leangt-s32 chain-onchip-slimgt-s32 --precision float64 > /dev/null
          $T --solver chain-onchip-nr chain-onchip-leangt chain-onchip-slimgt chain-onchip-thingt --precision float32 > /dev/null ;;
    pipe32) [ -d .device/head ] && python3 bench/tree_ab.py .device/head . --device cpu --solver chain-onchip-slimgt \
              chain-onchip-thingt --precision float32 --runs 8 --steps 20 --reps 1 --newton-test carried rate > /dev/null ;;
    final12|final12min) b --solver $TABLE_S64 --n 30 10 100 200 --newton-test carried
          b --solver $TABLE_S32 --n 30 10 100 200 --newton-test carried --precision float32
          b --solver chain-onchip-slimgt-s32 chain-onchip-thingt-s32 --block-dim 256 0 --newton-test carried ;;
    blk2|blkncu) b --solver chain-onchip-midgt-s32 --block-dim 160 192 224 --newton-test carried
          b --solver chain-onchip-midgt --block-dim 192 224 --newton-test carried --precision float32
          b --solver chain-onchip-slimgt --block-dim 256 320 --newton-test carried --precision float32 ;;
    blk)  b --solver chain-onchip-midgt-s32 --block-dim 256 288 96 --newton-test carried
          b --solver chain-onchip-midgt --block-dim 256 288 320 96 --newton-test carried --precision float32 ;;
    ratecheck) python3 bench/onchip_check.py --device cpu --runs 2 --steps 20 --solvers chain-unfused chain-onchip-midgt-s32 chain-onchip-midgt > /dev/null
          python3 bench/onchip_check.py --device cpu --runs 2 --steps 20 --precision float32 --solvers chain-unfused chain-onchip-midgt > /dev/null ;;
    confirm) b --solver chain-fused chain-onchip-midgt-s32 --newton-test carried
          b --solver chain-fused chain-onchip-midgt --newton-test carried --precision float32 ;;
    ktime) b --solver chain-fused chain-onchip-midgt-s32 --newton-test carried
          b --solver chain-fused chain-onchip-midgt --newton-test carried --precision float32 ;;
    warpscale) b --solver chain-onchip-leangt-s32 --block-dim 32 --newton-test carried
          b --solver chain-onchip-slimgt --block-dim 32 --newton-test carried --precision float32 ;;
    pred) b --solver chain-fused chain-onchip-leangt-s32 chain-onchip-midgt-s32 --newton-test carried update
          b --solver chain-fused chain-onchip-midgt chain-onchip-slimgt --newton-test carried update --precision float32 ;;
    mid)  b --solver chain-fused chain-onchip-leangt-s32 chain-onchip-midgt-s32 chain-onchip-leangt chain-onchip-midgt \
              --newton-test carried
          b --solver chain-fused chain-onchip-slimgt chain-onchip-midgt --newton-test carried --precision float32
          python3 bench/onchip_check.py --device cpu --runs 8 --n 30 --steps 20 --solvers chain-onchip-midgt \
              chain-onchip-midgt-s32 > /dev/null ;;
    stallncu) python3 bench/onchip_ncu.py --device cpu --runs 8 --steps 4 --newton-test carried \
              --solvers chain-fused chain-onchip-leangt-s32 chain-onchip-slimgt-s32 > /dev/null
          python3 bench/onchip_ncu.py --device cpu --runs 8 --steps 4 --newton-test carried --precision float32 \
              --solvers chain-fused chain-onchip-slimgt > /dev/null ;;
    boundncu) python3 bench/onchip_ncu.py --device cpu --runs 8 --steps 4 --newton-test carried \
              --solvers chain-fused chain-onchip-midgt-s32 > /dev/null
          python3 bench/onchip_ncu.py --device cpu --runs 8 --steps 4 --newton-test carried --precision float32 \
              --solvers chain-fused chain-onchip-slimgt chain-onchip-midgt > /dev/null ;;
    pipeab) [ -d .device/old ] && python3 bench/tree_ab.py .device/old . --device cpu --solver chain-onchip-nr \
              chain-onchip-leangt-s32 chain-onchip-slimgt-s32 --precision float64 --runs 8 --steps 20 --reps 1 > /dev/null
          python3 bench/onchip_check.py --device cpu --runs 8 --n 30 --steps 20 --solvers chain-onchip-f64 \
              chain-onchip-leangt-s32 > /dev/null ;;
    fig6pred) python3 bench/onchip_fig6.py --device cpu --runs 1 --variants global global-p0 auto global-ct global-ct-p0 > /dev/null ;;
    slimfig6) python3 bench/onchip_fig6.py --device cpu --runs 1 --variants global auto slimgt-s32-rt global-ct slimgt-s32-ct > /dev/null ;;
    fig6ct) python3 bench/onchip_fig6.py --device cpu --runs 1 --variants global global-ct midgt-s32-ct slimgt-s32-ct auto > /dev/null ;;
    fig6fast) bash bench/fast_sweeps.sh /tmp; toy /tmp/paper_fig6_left_fast.toml; toy /tmp/paper_fig6_right_full_fast.toml ;;
    lean32n) b --solver chain-fused chain-onchip-nr chain-onchip-leangt --n 10 100 200 --precision float32 ;;
    thr3d) python3 bench/throughput3d.py --device cpu --n 10 30 100 --runs 2 --steps 500 --repeats 1 \
              --engines "2d chain" "3d chain, planar start" "3d chain, 3d noise" > /dev/null ;;
  esac
done
mkdir -p .device
tar -cJf .device/aot.tar.xz -C "$WARP_FILAMENT_AOT_DIR" .
ls -la .device/aot.tar.xz
find "$WARP_FILAMENT_AOT_DIR" -name "*.cubin" | wc -l
