#!/usr/bin/env bash
# Maintainer script: the GPU measurements behind docs/performance.md on one CUDA machine, in one go.
#   usage: bash tools/gpu_measure.sh OUTDIR [DEADLINE_S [PREVIOUS_TREE]]
# Run from the repository root with warp_filament importable (installed, or PYTHONPATH=$PWD).  Fills
# Warp's kernel cache in parallel first (one small process per kernel variant), then writes to OUTDIR:
#   default_fp64.json, default_fp32.json   warp-filament bench with the defaults (N = 30, 1e5 and 1e6 runs)
#   variants_fp64.json, variants_fp32.json the default beside the fused chain in global memory over N and batch
#   previous_fp64.json, previous_fp32.json with PREVIOUS_TREE (a checkout of an older version): its default
#   fig5_left.txt, fig5_right.txt, *_summary.json   the paper's Fig. 5 sweeps end to end, and their classes
#   dim3_fp64.json                         3D beside 2D (N = 30, 1e5 runs, solve32 auto / off / on) with the
#                                          CUDA-vs-CPU check of 4 runs (where this Warp cannot compile for the CPU:
#                                          warp-filament bench --finish-check OUTDIR/dim3_fp64.json on any CPU machine)
#   now3d.json, previous3d.json, ncu3d_*.csv   3D throughput of this and PREVIOUS_TREE's kernel, and Nsight Compute
#                                          of one stepping launch of each (where ncu is installed)
# Each part is skipped once fewer seconds than it needs are left before DEADLINE_S (default 570).
set -u
OUTD=$1; DL=${2:-570}; PREV=${3:-}
mkdir -p "$OUTD"; T0=$(date +%s)
export PYTHONUNBUFFERED=1
left() { echo $(( DL - ($(date +%s) - T0) )); }
B="python3 -m warp_filament.cli bench --device cuda --steps 200 --max-gib 400"
NS="10 30 60 100 200"
part() {  # NAME NEED CMD...: run CMD (stdout to OUTDIR/NAME.log) if NEED seconds are left
  local name=$1 need=$2; shift 2
  local l=$(left); [ "$l" -lt "$need" ] && { echo "skip $name ($l s left)"; return; }
  local s=$(date +%s.%N)
  timeout "$l" "$@" > "$OUTD/$name.log" 2>&1; local rc=$?
  echo "$name rc=$rc $(python3 -c "print(round($(date +%s.%N) - $s, 1))") s"
}
sweep() {  # NAME TOML: wall time from process start to the merged store, then its class summary
  local name=$1 toml=$2 dir=$(mktemp -d)
  local s=$(date +%s.%N)
  timeout "$(left)" python3 -m warp_filament.cli sweep "$toml" --out "$dir/out" --device cuda > "$OUTD/$name.log" 2>&1
  echo "$name rc=$? wall $(python3 -c "print(round($(date +%s.%N) - $s, 2))") s" | tee "$OUTD/$name.txt"
  [ -f "$dir/out/sweep.h5" ] && python3 studies/phase_summary.py "$dir/out/sweep.h5" --json "$OUTD/${name}_summary.json" > /dev/null 2>&1
  rm -rf "$dir"
}
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv > "$OUTD/gpu.txt" 2>&1
# 1. kernel cache, in parallel: every variant the parts below build
jobs=$(mktemp)
for p in float64 float32; do
  for n in $NS; do for s in chain chain-global; do
    echo "$B --runs 64 --steps 4 --n $n --solver $s --precision $p" >> "$jobs"; done; done
  [ -n "$PREV" ] && echo "cd $PREV && PYTHONPATH=$PREV\${PYTHONPATH:+:\$PYTHONPATH} $B --runs 64 --steps 4 --solver chain --newton-test update --precision $p" >> "$jobs"
done
P3="python3 $PWD/tools/bench3d_versions.py"
echo "$B --runs 64 --steps 4 --dimension 2 3 --solve32 auto off on" >> "$jobs"
[ -n "$PREV" ] && echo "cd $PREV && PYTHONPATH=$PREV\${PYTHONPATH:+:\$PYTHONPATH} $P3 --runs 64 --steps 4" >> "$jobs"
for f in sweeps/paper_fig6_left.toml sweeps/paper_fig6_right_full.toml; do
  t=$(mktemp --suffix=.toml)
  sed -e 's/^runs_per_point = .*/runs_per_point = 2/' -e 's/^bu = .*/bu = [1.0, 10.0]/' -e 's/^a = {.*/a = [0.0, 0.5]/' \
      -e 's/^batch_runs = .*/batch_runs = 64/' "$f" > "$t"
  echo "d=\$(mktemp -d); python3 -m warp_filament.cli sweep $t --out \$d/o --device cuda; rm -rf \$d" >> "$jobs"
done
s=$(date +%s)
timeout $(( $(left) / 2 )) xargs -P 14 -d '\n' -n 1 bash -c 'eval "$1" > /dev/null 2>&1; echo "rc=$? $1"' _ < "$jobs" > "$OUTD/fill.txt"
echo "fill $(( $(date +%s) - s )) s, $(grep -c rc=0 "$OUTD/fill.txt") of $(wc -l < "$jobs") ok"
# 2. the defaults; the previous version's default beside them
part default_fp64 40 $B --runs 100000 1000000 --json "$OUTD/default_fp64.json"
part default_fp32 40 $B --runs 100000 1000000 --precision float32 --json "$OUTD/default_fp32.json"
if [ -n "$PREV" ]; then
  part previous_fp64 40 bash -c "cd $PREV && PYTHONPATH=$PREV:\$PYTHONPATH $B --solver chain --newton-test update --runs 100000 1000000 --json $OUTD/previous_fp64.json"
  part previous_fp32 40 bash -c "cd $PREV && PYTHONPATH=$PREV:\$PYTHONPATH $B --solver chain --newton-test update --runs 100000 1000000 --precision float32 --json $OUTD/previous_fp32.json"
fi
# 3. the paper's Fig. 5 end to end
[ "$(left)" -gt 60 ] && sweep fig5_left sweeps/paper_fig6_left.toml
[ "$(left)" -gt 80 ] && sweep fig5_right sweeps/paper_fig6_right_full.toml
# 4. 3D beside 2D; 3D against the previous version; the bound of each (Nsight Compute)
part dim3_fp64 60 $B --dimension 2 3 --runs 100000 --solve32 auto off on --check-cpu 4 --json "$OUTD/dim3_fp64.json"
part now3d 30 $P3 --runs 100000 --steps 200 --json "$OUTD/now3d.json"
[ -n "$PREV" ] && part previous3d 30 bash -c "cd $PREV && PYTHONPATH=$PREV:\$PYTHONPATH $P3 --runs 100000 --steps 200 --json $OUTD/previous3d.json"
NCU="ncu --profile-from-start off --kernel-name regex:advance --launch-count 1 --csv"
for sec in SpeedOfLight LaunchStats Occupancy MemoryWorkloadAnalysis ComputeWorkloadAnalysis WarpStateStats; do
  NCU="$NCU --section $sec"; done
if command -v ncu > /dev/null; then
  part ncu3d_now 90 bash -c "$NCU $P3 --runs 100000 --profile > $OUTD/ncu3d_now.csv"
  [ -n "$PREV" ] && part ncu3d_previous 90 bash -c "cd $PREV && PYTHONPATH=$PREV:\$PYTHONPATH $NCU $P3 --runs 100000 --profile > $OUTD/ncu3d_previous.csv"
fi
# 5. the variant table: the default beside the fused chain in global memory
part variants_fp64 120 $B --solver chain chain-global --n $NS --runs 10000 100000 1000000 --json "$OUTD/variants_fp64.json"
part variants_fp32 90 $B --solver chain chain-global --n $NS --runs 10000 100000 1000000 --precision float32 --json "$OUTD/variants_fp32.json"
echo "end, $(left) s left"
