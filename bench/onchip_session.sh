#!/usr/bin/env bash
# On-chip chain kernel vs the global fused chain on one GPU (device machine), kernels from
# .device/aot.tar.xz (bash bench/onchip_aot.sh on the CPU machine).
# Usage there: export PYTHONPATH=/tmp/site:$PWD; bash bench/onchip_session.sh "$OUT" [parts...]
set -u
OUT=${1:-out}; shift || true
PARTS=${*:-"info check thr64 thr32 thrn ncu"}
mkdir -p "$OUT"
export WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1
[ -f .device/aot.tar.xz ] && [ ! -f /tmp/warpcache/.aot ] && mkdir -p /tmp/warpcache && tar -xJf .device/aot.tar.xz -C /tmp/warpcache && touch /tmp/warpcache/.aot && echo "kernel cache from .device/aot.tar.xz"
B="python3 -m warp_filament.cli bench --device cuda --steps 200"
for part in $PARTS; do
  echo "=== $part $(date +%T)"
  case $part in
    info)  nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv ;;
    check) python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --json "$OUT/check_fp64.json"
           python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --precision float32 --solvers chain-onchip --json "$OUT/check_fp32.json" ;;
    thr64) $B --solver chain-fused chain-onchip chain-onchip-f64 chain-onchip-nr chain-fused-r1 --runs 10000 100000 1000000 --json "$OUT/thr_fp64.json" ;;
    thr32) $B --solver chain-fused chain-onchip --runs 10000 100000 1000000 --precision float32 --json "$OUT/thr_fp32.json" ;;
    thrn)  $B --solver chain-fused chain-onchip --n 10 30 100 200 --runs 100000 --json "$OUT/thr_n.json" ;;
    # second session: the lean layouts (more runs per block) against the same baselines
    check2) python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --solvers chain-onchip chain-onchip-leang chain-onchip-leant chain-onchip-leangt --json "$OUT/check2_fp64.json" ;;
    thr64b) $B --solver chain-fused chain-onchip chain-onchip-leang chain-onchip-leant chain-onchip-leangt --runs 100000 --json "$OUT/thr2_fp64.json" ;;
    thr32b) $B --solver chain-fused chain-onchip chain-onchip-leangt --runs 100000 --precision float32 --json "$OUT/thr2_fp32.json" ;;
    thrnb) $B --solver chain-fused chain-onchip-leangt --n 10 30 100 200 --runs 100000 --json "$OUT/thr2_n.json" ;;
    mini)  $B --solver chain-fused chain-onchip chain-onchip-leang chain-onchip-leangt --runs 100000 --json "$OUT/thr2_fp64.json"
           python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --solvers chain-onchip-leang chain-onchip-leangt --json "$OUT/check2_fp64.json" ;;
    ncu2)  NCU_SOLVERS="chain-fused chain-onchip-leangt" bash "$0" "$OUT" ncu ;;
    # NCU_RANGE / NCU_CMD / NCU_FILE: which launches, of which command, into which file (default: the
    # profiled region of bench/onchip_ncu.py for the solvers NCU_SOLVERS, into ncu.csv or ncu2.csv)
    ncu)   F="$OUT/${NCU_FILE:-ncu${NCU_SOLVERS:+2}.csv}"
           CMD=(python3 bench/onchip_ncu.py --solvers ${NCU_SOLVERS:-chain-fused chain-onchip})
           [ -n "${NCU_CMD:-}" ] && CMD=(bash -c "$NCU_CMD")
           timeout ${NCU_LIMIT:-240} ncu ${NCU_RANGE:---profile-from-start off} -k regex:advance --csv \
             --section SpeedOfLight --section Occupancy --section LaunchStats --section ComputeWorkloadAnalysis \
             --section MemoryWorkloadAnalysis ${NCU_EXTRA:-} \
             --metrics sm__inst_executed_pipe_fp64.avg.pct_of_peak_sustained_active,sm__pipe_fp64_cycles_active.avg.pct_of_peak_sustained_active,dram__bytes_read.sum,dram__bytes_write.sum,sm__sass_thread_inst_executed_op_dfma_pred_on.sum,sm__sass_thread_inst_executed_op_dadd_pred_on.sum,sm__sass_thread_inst_executed_op_dmul_pred_on.sum,sm__sass_thread_inst_executed_op_ffma_pred_on.sum,sm__sass_thread_inst_executed_op_fadd_pred_on.sum,sm__sass_thread_inst_executed_op_fmul_pred_on.sum,l1tex__data_bank_conflicts_pipe_lsu_mem_shared.sum,smsp__inst_executed.sum \
             "${CMD[@]}" > "$F" 2> "$OUT/ncu.err"; echo "ncu rc $?"; grep -v '^"' "$F" | tail -5; tail -3 "$OUT/ncu.err" ;;
  esac
done
echo "=== done $(date +%T)"
