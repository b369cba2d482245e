#!/usr/bin/env bash
# CUDA kernel cache (sm_90) for bench/onchip_session.sh, prepared on a machine without a GPU: the
# session's commands at toy sizes on the CPU device with WARP_FILAMENT_AOT_ARCH set (each kernel is
# its own module, named by its content hash, so the variants are exactly those the session builds).
#   usage: bash bench/onchip_aot.sh [ARCH [PARTS]]      (90: H100 / H200) -> .device/aot.tar.xz
#   (AOT_KEEP=1 adds to the existing cache tree; session 2 = parts check2 thr64b thr32b thrnb ncu2 extra)
set -eu
export WARP_FILAMENT_AOT_ARCH=${1:-90}
export WARP_FILAMENT_AOT_DIR=$PWD/.aotcache
[ -n "${AOT_KEEP:-}" ] || rm -rf "$WARP_FILAMENT_AOT_DIR"
B="python3 -m warp_filament.cli bench --device cpu --runs 8 --steps 20"
C="python3 bench/onchip_check.py --device cpu --runs 4 --steps 20"
PARTS=${2:-"check thr64 thr32 thrn ncu"}
for part in $PARTS; do
  case $part in      # the parts of bench/onchip_session.sh, at toy sizes
    check)  $C --n 30 > /dev/null; $C --n 30 --precision float32 --solvers chain-onchip > /dev/null ;;
    thr64)  $B --solver chain-fused chain-onchip chain-onchip-f64 chain-onchip-nr chain-fused-r1 > /dev/null ;;
    thr32)  $B --solver chain-fused chain-onchip --precision float32 > /dev/null ;;
    thrn)   $B --solver chain-fused chain-onchip --n 10 100 200 > /dev/null ;;
    ncu)    python3 bench/onchip_ncu.py --device cpu --runs 64 --steps 10 > /dev/null ;;
    check2) $C --n 30 10 100 --solvers chain-onchip chain-onchip-lean chain-onchip-leang > /dev/null ;;
    thr64b) $B --solver chain-fused chain-onchip chain-onchip-lean chain-onchip-leang > /dev/null ;;
    thr32b) $B --solver chain-fused chain-onchip chain-onchip-lean chain-onchip-leang --precision float32 > /dev/null ;;
    thrnb)  $B --solver chain-fused chain-onchip chain-onchip-lean chain-onchip-leang --n 10 30 100 200 > /dev/null ;;
    extra)  $C --n 30 10 100 --solvers chain-onchip-leant chain-onchip-leangt > /dev/null
            $B --solver chain-onchip-leant chain-onchip-leangt > /dev/null
            $B --solver chain-onchip-leangt --precision float32 > /dev/null
            $B --solver chain-onchip-leangt --n 10 30 100 200 > /dev/null ;;
    ncu2)   python3 bench/onchip_ncu.py --device cpu --runs 64 --steps 10 --solvers chain-fused chain-onchip-leang chain-onchip-leangt > /dev/null ;;
  esac
done
mkdir -p .device
tar -cJf .device/aot.tar.xz -C "$WARP_FILAMENT_AOT_DIR" .
ls -la .device/aot.tar.xz
find "$WARP_FILAMENT_AOT_DIR" -name "*.cubin" | wc -l
