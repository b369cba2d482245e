#!/usr/bin/env bash
# One batched GPU session (device machine): throughput, CPU-vs-CUDA agreement, CUDA tests, Fig. 6 sweep.
# Usage there: export PYTHONPATH=/tmp/site:$PWD; bash bench/gpu_session.sh "$OUT" [parts...]
# (part wp needs out/wp_refs.npz from bench/work_precision.py on the CPU, carried along)
set -u
OUT=${1:-out}; shift || true
PARTS=${*:-"info thr demo test thrn thrb thr32 fig6"}
mkdir -p "$OUT"
export WARP_CACHE_PATH=/tmp/warpcache
. "$(dirname "$0")/table_solvers.sh"          # TABLE_S64, TABLE_S32
# Nsight Compute sections with the warp states (cycles per issued instruction by stall reason)
NCU_WARP_STATES="--section WarpStateStats --section InstructionStats --print-details all"
# kernels compiled ahead of time on a CPU machine (bench/aot_cache.sh), carried as aot.tar.xz
for f in /tmp/wz/aot.tar.xz .device/aot.tar.xz; do
  [ -f "$f" ] && [ ! -f /tmp/warpcache/.aot ] && mkdir -p /tmp/warpcache && tar -xJf "$f" -C /tmp/warpcache && touch /tmp/warpcache/.aot && echo "kernel cache from $f"
done
# sweeps/NAME.toml for each NAME, each timed from process start to the merged store with classes
# (wall printed; class summary in $OUT/NAME_summary.json; batch files removed)
timed_sweeps() {
  for f in "$@"; do
    s=$(date +%s.%N); timeout ${FIG6_LIMIT:-300} python3 -m warp_filament.cli sweep sweeps/$f.toml --out /tmp/$f --device cuda 2>&1 | tail -2
    echo "$f wall $(python3 -c "print(round($(date +%s.%N) - $s, 1))") s"
    [ -f /tmp/$f/sweep.h5 ] && python3 bench/phase_summary.py /tmp/$f/sweep.h5 --json "$OUT/${f}_summary.json" > /dev/null
    rm -rf /tmp/$f/batches
  done
}
# tree_check TREE NAME PRECISION SOLVER...: bench/onchip_check.py of TREE's package (its on-chip
# kernels against the fused chain on CUDA, 1e4 runs, N = 30) into $OUT/NAME.json
tree_check() {
  local tree=$1 name=$2 prec=$3; shift 3
  (cd "$tree" && PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 \
     --precision "$prec" --solvers "$@" --json "$OUT/$name.json")
}
for part in $PARTS; do
  echo "=== $part $(date +%T)"
  case $part in
    info) nvidia-smi --query-gpu=name,memory.total,clocks.max.sm --format=csv; python3 -c "import warp as wp; wp.init()" ;;
    thr)  python3 bench/throughput.py --device cuda --solver chain chain-unfused dense --runs 10000 100000 --steps 200 --json "$OUT/thr_fp64.json" ;;
    thrn) python3 bench/throughput.py --device cuda --solver chain --n 10 30 100 200 --runs 100000 --steps 200 --json "$OUT/thr_n.json" ;;
    thrb) python3 bench/throughput.py --device cuda --solver chain --runs 1 100 1000 10000 100000 1000000 --steps 200 --json "$OUT/thr_batch.json" ;;
    thr32) python3 bench/throughput.py --device cuda --solver chain chain-unfused dense --runs 10000 100000 --steps 200 --precision float32 --json "$OUT/thr_fp32.json" ;;
    # the device machine has no CPU compiler: compare here with bench/compare_devices.py --store demo_cuda.h5
    demo) python3 -m warp_filament.cli run sweeps/demo.toml --out "$OUT/demo_cuda.h5" --device cuda 2>&1 | tail -1 ;;
    test) python3 -m pytest -q -x tests/test_physics.py -k "end_positions and cuda" 2>&1 | tail -3 ;;
    fig6) s=$(date +%s); timeout ${FIG6_LIMIT:-300} python3 -m warp_filament.cli sweep sweeps/paper_fig6_left.toml --out /tmp/fig6 --device cuda 2>&1 | tail -5
          echo "fig6 wall $(( $(date +%s) - s )) s"
          [ -f /tmp/fig6/sweep.h5 ] && python3 bench/phase_summary.py /tmp/fig6/sweep.h5 --json "$OUT/fig6_summary.json" --png "$OUT/fig6_classes.png" | tail -45 ;;
    stab) timeout 240 python3 -m pytest -q -x tests/test_stability.py -k cuda 2>&1 | tail -3
          timeout 300 python3 bench/stability.py --device cuda --no-scan --no-n200 --out "$OUT/stability_cuda.md" 2>&1 | tail -3 ;;
    wp)   timeout ${WP_LIMIT:-420} python3 bench/work_precision.py --device cuda --batch 4096 --no-scipy --refs out/wp_refs.npz --csv "$OUT/wp_gpu.csv" --png "$OUT/wp_gpu.png" 2>&1 | tail -3 ;;
    stat) timeout ${STAT_LIMIT:-240} python3 bench/statistics_accuracy.py --device cuda --json "$OUT/stat_gpu.json" 2>&1 | tail -40 ;;
    effects) python3 bench/effects_cost.py --device cuda --runs 100000 --steps 200 | tee "$OUT/effects_cuda.jsonl" ;;
    fig6_16k) sed 's/^scheme = "bdf3"/scheme = "bdf3"\nsteps = 16000/' sweeps/paper_fig6_left.toml > /tmp/f16.toml
          s=$(date +%s); timeout ${FIG6_LIMIT:-300} python3 -m warp_filament.cli sweep /tmp/f16.toml --out /tmp/fig6_16k --device cuda 2>&1 | tail -2
          echo "fig6_16k wall $(( $(date +%s) - s )) s"
          [ -f /tmp/fig6_16k/sweep.h5 ] && python3 bench/phase_summary.py /tmp/fig6_16k/sweep.h5 --json "$OUT/fig6_16k_summary.json" --png "$OUT/fig6_16k_classes.png" | head -8 ;;
    fig6r) s=$(date +%s); timeout ${FIG6_LIMIT:-300} python3 -m warp_filament.cli sweep sweeps/paper_fig6_right.toml --out /tmp/fig6r --device cuda 2>&1 | tail -2
          echo "fig6r wall $(( $(date +%s) - s )) s"
          [ -f /tmp/fig6r/sweep.h5 ] && python3 -m warp_filament.cli plot regions /tmp/fig6r/sweep.h5 --out "$OUT/fig6_right_regions.png" && python3 bench/phase_summary.py /tmp/fig6r/sweep.h5 --json "$OUT/fig6r_summary.json" > /dev/null ;;
    # the paper's whole Fig. 6, each panel timed from process start to the merged store with classes
    fig6both) timed_sweeps paper_fig6_left paper_fig6_right_full ;;
    # the kernels package refactor against the tree before it, interleaved processes, best of 2 (bench/tree_ab.py);
    # .device/old, carried: git archive 7dd3486 warp_filament kernels | tar -x -C .device/old, then the symlink
    # .device/old/warp_filament/kernels replaced by the folder (links are not carried)
    treeab) timeout ${TREEAB_LIMIT:-150} python3 bench/tree_ab.py .device/old . --device cuda --solver chain-fused chain \
              --precision float64 float32 --runs 100000 --steps 200 --reps 2 --json "$OUT/tree_ab.json" ;;
    # session 4: fp32 cost against N; the refactor A/B of the on-chip kernels, reuse set explicitly in both trees
    lean32n) python3 -m warp_filament.cli bench --device cuda --steps 200 --solver chain-fused chain-onchip-nr \
              chain-onchip-leangt --n 10 100 200 --runs 100000 --precision float32 --json "$OUT/lean_n_fp32.json" ;;
    treeab2) timeout ${TREEAB_LIMIT:-150} python3 bench/tree_ab.py .device/old . --device cuda \
              --solver chain-onchip chain-onchip-nr chain-onchip-leangt --precision float64 --runs 100000 --steps 200 \
              --reps 2 --json "$OUT/tree_ab_onchip.json" ;;
    # session 5: the Newton step's linear algebra in float32 (solve_precision) and the contraction-rate
    # acceptance test (newton_test), side by side with the float64 kernels they derive from, on the bench
    # (N, batch) and on the Fig. 6 batch (classes, Newton counts)
    s32) B="python3 -m warp_filament.cli bench --device cuda --steps 200"
          S="chain-fused chain-onchip-nr chain-onchip-s32 chain-onchip-leangt chain-onchip-leangt-s32"
          $B --solver $S --n 30 10 100 --runs 100000 --newton-test update rate --json "$OUT/s32_n.json"
          $B --solver $S --runs 10000 1000000 --newton-test update rate --json "$OUT/s32_batch.json"
          python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --solvers chain-onchip-s32 chain-onchip-leangt-s32 \
              --json "$OUT/s32_check.json" ;;
    # session 5b: fewer numbers per link on chip (slim-global-t: 5, thin-global-t: 3), wider blocks
    slim) B="python3 -m warp_filament.cli bench --device cuda --steps 200"
          S="chain-fused chain-onchip-leangt chain-onchip-leangt-s32 chain-onchip-slimgt chain-onchip-slimgt-s32 chain-onchip-thingt chain-onchip-thingt-s32"
          S4="chain-fused chain-onchip-leangt-s32 chain-onchip-slimgt-s32 chain-onchip-thingt-s32"
          $B --solver $S --n 30 10 --runs 100000 --newton-test update rate --json "$OUT/slim_n.json"
          $B --solver $S4 --n 100 --runs 100000 --newton-test rate --json "$OUT/slim_n100.json"
          $B --solver $S4 --runs 1000000 --newton-test rate --json "$OUT/slim_batch.json"
          $B --solver chain-onchip-slimgt-s32 chain-onchip-thingt-s32 --runs 100000 --block-dim 256 320 --newton-test rate \
              --json "$OUT/slim_blocks.json"
          $B --solver chain-fused chain-onchip-nr chain-onchip-leangt chain-onchip-slimgt chain-onchip-thingt --runs 100000 \
              --precision float32 --newton-test update rate --json "$OUT/slim_fp32.json"
          python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --solvers chain-onchip-slimgt chain-onchip-slimgt-s32 \
              chain-onchip-thingt chain-onchip-thingt-s32 --json "$OUT/slim_check.json" ;;
    # 16 warps per SM for thin-global-t: 448 and 512 threads both get 128 registers (4 warps per SM
    # sub-partition, 16384 registers each), so 512 costs no more registers than the automatic 448
    thin512) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --runs 100000 --newton-test rate carried"
          $B --solver chain-onchip-thingt-s32 chain-onchip-thingt --block-dim 384 448 512 --json "$OUT/thin512.json"
          $B --solver chain-onchip-thingt --block-dim 384 448 512 --precision float32 --json "$OUT/thin512_fp32.json" ;;
    # the bench line of slimtiny alone: fused chain against three fp32-solve layouts, rate and carried tests
    slim1) python3 -m warp_filament.cli bench --device cuda --steps 200 --runs 100000 --solver chain-fused \
              chain-onchip-leangt-s32 chain-onchip-slimgt-s32 chain-onchip-thingt-s32 --newton-test rate carried \
              --json "$OUT/slim_tiny.json" ;;
    # the least of slimmin and thin512 (a short device lease)
    slimtiny) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --runs 100000"
          bash "$0" "$OUT" slim1
          $B --solver chain-onchip-thingt-s32 --block-dim 384 512 --newton-test carried --json "$OUT/thin_tiny.json"
          $B --solver chain-fused chain-onchip-slimgt chain-onchip-thingt --precision float32 --newton-test rate carried \
              --json "$OUT/slim_tiny_fp32.json" ;;
    # 2026-12-21: the on-chip kernels' global loads software-pipelined (PIPE: full and lean layouts)
    # and one sincos per link, against the tree before (.device/old: git archive fcd2bf6 warp_filament)
    pipeab) timeout ${TREEAB_LIMIT:-200} python3 bench/tree_ab.py .device/old . --device cuda \
              --solver ${PIPE_SOLVERS:-chain-onchip-nr chain-onchip-leangt-s32 chain-onchip-slimgt-s32} --precision float64 \
              --runs 100000 --steps 200 --reps 2 --newton-test ${PIPE_TESTS:-update carried} --json "$OUT/pipe_ab.json"
          # sincos: the full layout with float64 factors was bitwise the fused chain's (session 1)
          python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --solvers chain-onchip-f64 \
              chain-onchip-leangt-s32 --json "$OUT/pipe_check.json" ;;
    # the global loads pipelined in slim / thin too, in float32 only (.device/head: git archive of the
    # tree before, where PIPE was off in slim / thin)
    pipe32) timeout ${TREEAB_LIMIT:-200} python3 bench/tree_ab.py .device/head . --device cuda \
              --solver chain-onchip-slimgt chain-onchip-thingt --precision float32 \
              --runs 100000 --steps 200 --reps 2 --newton-test carried rate --json "$OUT/pipe32_ab.json" ;;
    # the side-by-side table of issue 12 with the pipelined kernels: N = 10..200 at batch 1e5 and
    # batches 1e4 / 1e6 at N = 30, fp64 and fp32, the carried test (session 5's tables: update / rate)
    final12) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried"
          $B --solver $TABLE_S64 --n 30 10 100 200 --runs 100000 --json "$OUT/final_n_fp64.json"
          $B --solver $TABLE_S64 --runs 10000 1000000 --json "$OUT/final_batch_fp64.json"
          $B --solver $TABLE_S32 --n 30 10 100 200 --runs 100000 --precision float32 --json "$OUT/final_n_fp32.json"
          $B --solver $TABLE_S32 --runs 10000 1000000 --precision float32 --json "$OUT/final_batch_fp32.json"
          # slim / thin pipelined in fp64 too: blocks of 256 (register cap 255) against their own (384, 448)
          $B --solver chain-onchip-slimgt-s32 chain-onchip-thingt-s32 --runs 100000 --block-dim 256 0 \
              --json "$OUT/final_block256.json" ;;
    # throughput against warps per SM: 32-run blocks, 132 x w of them (w per SM), N = 30, carried test;
    # lean-global-t (float32 solve) holds at most 7 such blocks per SM, slim-global-t fp32 12
    warpscale) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --block-dim 32 --newton-test carried"
          $B --solver chain-onchip-leangt-s32 --runs $(for w in 1 2 3 4 5 6 7 8; do echo $((4224 * w)); done) \
              --json "$OUT/warpscale_fp64.json"
          $B --solver chain-onchip-slimgt --precision float32 \
              --runs $(for w in 1 2 3 4 6 8 10 12 14; do echo $((4224 * w)); done) --json "$OUT/warpscale_fp32.json" ;;
    # the N = 30 columns of final12 alone (batch 1e5 and 1e6; measured in session 13 before the
    # tables had mid-global-t)
    final12min) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried --runs 100000 1000000"
          $B --solver $TABLE_S64 --json "$OUT/final_n30_fp64.json"
          $B --solver $TABLE_S32 --precision float32 --json "$OUT/final_n30_fp32.json" ;;
    # mid-global-t in blocks of 288 and 96 (9 warps per SM: the register cap of mid-global-t with the
    # float32 solve, 221 registers) and, fp32 (166 registers), 320 (10 warps) against 256 (8 warps),
    # N = 30, carried test
    blk)  B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried --runs 100000 1000000"
          $B --solver chain-onchip-midgt-s32 --block-dim 256 288 96 --json "$OUT/blk_fp64.json"
          $B --solver chain-onchip-midgt --block-dim 256 288 320 96 --precision float32 --json "$OUT/blk_fp32.json" ;;
    # mid-global-t in blocks of 160, 192 and 224 (5 / 6 / 7 warps per SM, 92 kB of L1 left beside the
    # shared memory instead of 60 kB at 256, and a global working set of the resident runs (theta,
    # b, trig cache: 32 B per link in fp64) of 20 / 24 / 28 MB instead of 32 MB in the 50 MB L2),
    # slim-global-t fp32 in blocks of 256 and 320 (8 / 10 warps, 92 / 60 kB of L1) beside its 384
    # (12 warps, 28 kB), N = 30, carried test
    blk2) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried --runs 100000 1000000"
          $B --solver chain-onchip-midgt-s32 --block-dim 160 192 224 256 --json "$OUT/blk2_fp64.json"
          $B --solver chain-onchip-midgt --block-dim 192 224 256 --precision float32 --json "$OUT/blk2_fp32.json"
          $B --solver chain-onchip-slimgt --block-dim 256 320 384 --precision float32 --json "$OUT/blk2_slim_fp32.json" ;;
    # DRAM traffic and L2 hit rate of mid-global-t with the float32 solve by block size (Nsight
    # Compute, ncu's locked clocks, the advance launches of the batch-1e5 calls), N = 30, carried test
    blkncu) K="ncu --metrics gpu__time_duration.sum,dram__bytes_read.sum,dram__bytes_write.sum,lts__t_sector_hit_rate.pct,l1tex__t_sector_hit_rate.pct --csv -k regex:advance_onchip"
          B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried --runs 100000"
          timeout ${NCU_LIMIT:-200} $K $B --solver chain-onchip-midgt-s32 --block-dim 160 192 256 > "$OUT/blkncu_fp64.csv" 2> "$OUT/blkncu.err"
          xz -9 "$OUT"/blkncu_fp64.csv ;;
    # the bench's kernel time split by kernel (Nsight Compute's gpu__time_duration at the card's own
    # clocks): stepping (advance), records and init of the batch-1e5 calls, N = 30, carried test
    ktime) K="ncu --clock-control none --metrics gpu__time_duration.sum --csv -k regex:advance|record|init"
          B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried --runs 100000"
          timeout ${NCU_LIMIT:-200} $K $B --solver chain-fused chain-onchip-midgt-s32 > "$OUT/ktime_fp64.csv" 2> "$OUT/ktime.err"
          timeout ${NCU_LIMIT:-200} $K $B --solver chain-fused chain-onchip-midgt --precision float32 > "$OUT/ktime_fp32.csv" 2>> "$OUT/ktime.err"
          xz -9 "$OUT"/ktime_fp*.csv ;;
    # mid-global-t (6 numbers per link on chip: x kept, wx, wy recomputed; blocks of 256 at N = 30)
    # beside lean-global-t and slim-global-t, N = 30, batch 1e5 and 1e6, carried test
    mid) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried --runs 100000 1000000"
          $B --solver chain-fused chain-onchip-leangt-s32 chain-onchip-midgt-s32 chain-onchip-leangt chain-onchip-midgt \
              --json "$OUT/mid_fp64.json"
          $B --solver chain-fused chain-onchip-slimgt chain-onchip-midgt --precision float32 --json "$OUT/mid_fp32.json"
          python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --solvers chain-onchip-midgt chain-onchip-midgt-s32 \
              --json "$OUT/mid_check.json" ;;
    # this tree (default predictor) against the tree before the predictor (.device/head3: git archive
    # 867179f warp_filament), interleaved processes, best of 2
    headab) T="python3 bench/tree_ab.py ${HEAD_A:-.device/head3} . --device cuda --runs 100000 --steps 200 --reps 2 --newton-test carried update"
          timeout ${TREEAB_LIMIT:-200} $T --solver chain-fused chain-onchip-midgt-s32 chain-onchip-nr --precision float64 \
              --json "$OUT/head_ab_fp64.json"
          timeout ${TREEAB_LIMIT:-200} $T --solver chain-fused chain-onchip-midgt chain-onchip-nr --precision float32 \
              --json "$OUT/head_ab_fp32.json" ;;
    # tree B (ROT_B, default this one) against tree A (ROT_A, default .device/head4: git archive
    # 20c01f3 warp_filament, the tree before session 15), interleaved processes, best of 2; solvers
    # ROT_S64 / ROT_S32, JSON $OUT/ROT_NAME_fp64.json / _fp32.json
    rotab) T="python3 bench/tree_ab.py ${ROT_A:-.device/head4} ${ROT_B:-.} --device cuda --runs 100000 --steps 200 --reps 2 --newton-test carried"
          timeout ${TREEAB_LIMIT:-200} $T --solver ${ROT_S64:-chain-fused chain-onchip-midgt-s32 chain-onchip-leangt-s32 chain-onchip-midgt} \
              --precision float64 --json "$OUT/${ROT_NAME:-rot_ab}_fp64.json"
          timeout ${TREEAB_LIMIT:-200} $T --solver ${ROT_S32:-chain-onchip-midgt chain-onchip-slimgt chain-onchip-thingt} \
              --precision float32 --json "$OUT/${ROT_NAME:-rot_ab}_fp32.json" ;;
    # the targets' rows only (N = 30, batch 1e5 and 1e6, carried test): fused chain and mid-global-t
    confirm) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --newton-test carried --runs 100000 1000000"
          $B --solver chain-fused chain-onchip-midgt-s32 --json "$OUT/confirm_fp64.json"
          $B --solver chain-fused chain-onchip-midgt --precision float32 --json "$OUT/confirm_fp32.json" ;;
    # Fig. 6 left end to end, tree FIG6_A (default .device/old) and this tree, interleaved, twice
    fig6ab) for t in ${FIG6_A:-.device/old} . ${FIG6_A:-.device/old} .; do
            (cd "$t" && s=$(date +%s.%N) && PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH} timeout ${FIG6_LIMIT:-120} \
               python3 -m warp_filament.cli sweep sweeps/paper_fig6_left.toml --out /tmp/fig6ab --device cuda > /dev/null 2>&1
             echo "fig6ab $t wall $(python3 -c "print(round($(date +%s.%N) - $s, 1))") s"; rm -rf /tmp/fig6ab)
          done ;;
    # the rate solve of the fused variants (init, records: chain.rate_sweep) against the unfused
    # kernels' (newton.rate_solve): chain-unfused, the on-chip kernels against the fused chain on CUDA
    ratecheck) tree_check . ratecheck float64 chain-unfused chain-onchip-midgt-s32 chain-onchip-midgt
          tree_check . ratecheck_fp32 float32 chain-unfused chain-onchip-midgt ;;
    # the on-chip kernels of tree CHECK_TREE (default .) against the fused chain on CUDA (records)
    check) tree_check ${CHECK_TREE:-.} check float64 chain-onchip-midgt chain-onchip-midgt-s32 chain-onchip-leangt-s32
          tree_check ${CHECK_TREE:-.} check_fp32 float32 chain-onchip-midgt chain-onchip-slimgt ;;
    # per-instruction stall samples (SASS) of one launch of each on-chip kernel of NCU_SOLVERS
    # (default mid-global-t with the float32 solve), carried test: where the warps wait
    srcncu) timeout ${NCU_LIMIT:-300} ncu --profile-from-start off -k regex:advance_onchip --launch-count ${NCU_COUNT:-2} \
              --section SourceCounters --section WarpStateStats --page source --print-source sass --csv \
              python3 bench/onchip_ncu.py --newton-test carried ${NCU_PREC:-} --solvers ${NCU_SOLVERS:-chain-onchip-midgt-s32} \
              > "$OUT/${NCU_FILE:-ncu_src.csv}" 2> "$OUT/ncu_src.err"; echo "ncu rc $?"; tail -3 "$OUT/ncu_src.err"
          xz -9 "$OUT/${NCU_FILE:-ncu_src.csv}" ;;
    # the Newton predictor through order + x history points (x = 0..3, predictor_extra), carried and
    # update tests, N = 30, batch 1e5, side by side in one process per precision
    pred) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --runs 100000 --predictor-extra 0 1 2 3 --newton-test carried update"
          $B --solver chain-fused chain-onchip-leangt-s32 chain-onchip-midgt-s32 --json "$OUT/pred_fp64.json"
          $B --solver chain-fused chain-onchip-midgt chain-onchip-slimgt --precision float32 --json "$OUT/pred_fp32.json" ;;
    # warp stall reasons (per issued instruction) of the fastest N = 30 kernels, carried test; solvers
    # STALL_S64 / STALL_S32, CSV $OUT/STALL_NAME.csv / STALL_NAME_fp32.csv
    stallncu) NCU_FILE=${STALL_NAME:-ncu_stall}.csv NCU_EXTRA="$NCU_WARP_STATES" \
              NCU_CMD="python3 bench/onchip_ncu.py --newton-test carried --solvers ${STALL_S64:-chain-fused chain-onchip-leangt-s32 chain-onchip-slimgt-s32}" \
              bash bench/onchip_session.sh "$OUT" ncu
          NCU_FILE=${STALL_NAME:-ncu_stall}_fp32.csv NCU_EXTRA="$NCU_WARP_STATES" \
              NCU_CMD="python3 bench/onchip_ncu.py --newton-test carried --precision float32 --solvers ${STALL_S32:-chain-fused chain-onchip-slimgt}" \
              bash bench/onchip_session.sh "$OUT" ncu ;;
    # the bound table (bench/ncu_table.py) of the issue's fastest N = 30 kernels beside the fused
    # chain, carried test: mid-global-t with the float32 solve (fp64), slim- and mid-global-t (fp32)
    boundncu) STALL_NAME=ncu_bound STALL_S64="chain-fused chain-onchip-midgt-s32" \
              STALL_S32="chain-fused chain-onchip-slimgt chain-onchip-midgt" bash "$0" "$OUT" stallncu
          xz -9 "$OUT"/ncu_bound*.csv ;;
    # two links per iteration of the backward and update passes (UNROLL), against the tree before
    # (.device/head2: git archive 5f063e5 warp_filament)
    unrollab) T="python3 bench/tree_ab.py ${UNROLL_A:-.device/head2} ${UNROLL_B:-.} --device cuda --runs 100000 --steps 200 --reps 2 --newton-test carried"
          timeout ${TREEAB_LIMIT:-200} $T --solver chain-onchip-nr chain-onchip-leangt-s32 chain-onchip-slimgt-s32 \
              --precision float64 --json "$OUT/unroll_ab_fp64.json"
          timeout ${TREEAB_LIMIT:-200} $T --solver chain-onchip-nr chain-onchip-leangt chain-onchip-slimgt chain-onchip-thingt \
              --precision float32 --json "$OUT/unroll_ab_fp32.json" ;;
    # the least of slimtiny and pipeab (a short device lease)
    pipemin) bash "$0" "$OUT" slim1
          PIPE_SOLVERS="chain-onchip-nr chain-onchip-leangt-s32" PIPE_TESTS=carried TREEAB_LIMIT=150 bash "$0" "$OUT" pipeab ;;
    # the least of part slim: N = 30, batch 1e5, rate test, fp64 and fp32
    slimmin) B="python3 -m warp_filament.cli bench --device cuda --steps 200 --runs 100000 --newton-test rate carried"
          $B --solver chain-fused chain-onchip-leangt-s32 chain-onchip-slimgt chain-onchip-slimgt-s32 chain-onchip-thingt \
              chain-onchip-thingt-s32 --json "$OUT/slim_min.json"
          $B --solver chain-fused chain-onchip-nr chain-onchip-slimgt chain-onchip-thingt --precision float32 \
              --json "$OUT/slim_min_fp32.json" ;;
    # the Fig. 6 batch (20 000 runs) in the global fused kernel with the predictor through order + 1
    # points (the default) and through order, the automatic on-chip kernel, update and carried tests
    fig6pred) timeout ${ONCHIP6_LIMIT:-200} python3 bench/onchip_fig6.py --device cuda --variants global global-p0 auto \
              global-ct global-ct-p0 --json "$OUT/fig6_pred.json" ;;
    # the Fig. 6 batch (20 000 runs) with the carried test in the global fused kernel and in the
    # on-chip mid- and slim-global-t kernels (float32 solve, turned trig cache), and the automatic choice
    fig6ct) timeout ${ONCHIP6_LIMIT:-200} python3 bench/onchip_fig6.py --device cuda --variants global global-ct midgt-s32-ct \
              slimgt-s32-ct auto --json "$OUT/fig6_ct.json" ;;
    slimfig6) timeout ${ONCHIP6_LIMIT:-200} python3 bench/onchip_fig6.py --device cuda --variants global auto slimgt-s32-rt global-ct slimgt-s32-ct \
              --json "$OUT/slim_fig6.json" ;;
    slimncu) NCU_SOLVERS="chain-onchip-leangt-s32 chain-onchip-slimgt-s32 chain-onchip-thingt-s32 chain-onchip-thingt" NCU_FILE=ncu_slim.csv \
              NCU_EXTRA="--section WarpStateStats --section InstructionStats" bash bench/onchip_session.sh "$OUT" ncu
          # the SASS of the on-chip kernels (static opcode counts), where the machine has the disassembler
          for c in $(ls -d ${WARP_CACHE_PATH:-$HOME/.cache/warp}/*/*advance_onchip* 2>/dev/null | head -40); do
            f=$(ls $c/*.cubin 2>/dev/null | head -1); [ -n "$f" ] || continue
            command -v cuobjdump > /dev/null && { echo "=== $(basename $c)"; cuobjdump -sass "$f"; } >> /tmp/sass.txt 2>&1
          done; [ -f /tmp/sass.txt ] && xz -c /tmp/sass.txt > "$OUT/sass.txt.xz"; ls -la "$OUT" | grep sass ;;
    # the whole Fig. 6 with integrator.newton_test = ${FAST_TEST:-carried} (session 5: "rate") and
    # solve_precision = "float32" (copies of the sweep files)
    fig6fast) bash bench/fast_sweeps.sh sweeps
              timed_sweeps paper_fig6_left_fast paper_fig6_right_full_fast
              rm -f sweeps/*_fast.toml ;;
    s32fig6) timeout ${ONCHIP6_LIMIT:-200} python3 bench/onchip_fig6.py --device cuda --variants global auto s32 leangt-s32 global-rt leangt-s32-rt \
              --json "$OUT/s32_fig6.json" ;;
    s32ncu) NCU_SOLVERS="chain-onchip-leangt chain-onchip-leangt-s32 chain-onchip-s32" NCU_FILE=ncu_s32.csv \
              bash bench/onchip_session.sh "$OUT" ncu ;;
    # the 3D stepping kernel (N = 30, 2e4 runs, 3D noise): launches 11-13, past the warm-up call's 10
    ncu3d) NCU_RANGE="--launch-skip 10 --launch-count 3" NCU_FILE=ncu_3d.csv NCU_CMD="python3 bench/throughput3d.py \
              --device cuda --n 30 --runs 20000 --steps 100 --repeats 1 --engines '3d chain, 3d noise'" \
              bash bench/onchip_session.sh "$OUT" ncu ;;
    # session 3: the on-chip layouts on the Fig. 6 batch (reuse on/off: the extra flagged runs), lean-global-t
    # at other N, batches and fp32, 3D beside 2D, the 3D Fig. 6 sweep
    onchip6) timeout ${ONCHIP6_LIMIT:-200} python3 bench/onchip_fig6.py --device cuda --variants ${ONCHIP6_VARIANTS:-global auto leangt} \
              --json "$OUT/onchip_fig6.json" ;;
    lean) B="python3 -m warp_filament.cli bench --device cuda --steps 200"
          $B --solver chain-fused chain-onchip-nr chain-onchip-leangt --n 10 30 100 200 --runs 100000 --json "$OUT/lean_n.json"
          $B --solver chain-fused chain-onchip-nr chain-onchip-leangt --runs 10000 1000000 --json "$OUT/lean_batch.json"
          $B --solver chain-fused chain-onchip-nr chain-onchip-leangt --runs 10000 100000 1000000 --precision float32 --json "$OUT/lean_fp32.json" ;;
    thr3d) timeout ${THR3D_LIMIT:-240} python3 bench/throughput3d.py --device cuda --n 30 10 100 --runs 10000 100000 --steps 500 \
              --engines "2d chain" "3d chain, planar start" "3d chain, 3d noise" --out "$OUT/thr3d.json" ;;
    fig6_3d) timed_sweeps paper_fig6_left_3d ;;
    published) s=$(date +%s); timeout 300 python3 -m warp_filament.cli sweep sweeps/paper_fig6_left_published.toml --out /tmp/fig6p --device cuda 2>&1 | tail -1
          echo "published wall $(( $(date +%s) - s )) s"
          [ -f /tmp/fig6p/sweep.h5 ] && python3 bench/phase_summary.py /tmp/fig6p/sweep.h5 --json "$OUT/fig6_published_summary.json" --png "$OUT/fig6_published.png" | head -45 ;;
    contact6) s=$(date +%s); timeout ${CONTACT_LIMIT:-400} python3 -m warp_filament.cli sweep sweeps/paper_fig6_left_contact.toml --out /tmp/fig6c --device cuda 2>&1 | tail -1
          echo "contact6 wall $(( $(date +%s) - s )) s"
          [ -f /tmp/fig6c/sweep.h5 ] && python3 bench/phase_summary.py /tmp/fig6c/sweep.h5 --json "$OUT/fig6_contact_summary.json" --png "$OUT/fig6_contact.png" | head -45 ;;
  esac
done
echo "=== done $(date +%T)"
