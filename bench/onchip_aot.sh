#!/usr/bin/env bash
# CUDA kernel cache (sm_90) for bench/onchip_session.sh, prepared on a machine without a GPU: the
# session's commands at toy sizes on the CPU device with WARP_FILAMENT_AOT_ARCH set (each kernel is
# its own module, named by its content hash, so the variants are exactly those the session builds).
#   usage: bash bench/onchip_aot.sh [ARCH]      (90: H100 / H200) -> .device/aot.tar.xz
set -eu
export WARP_FILAMENT_AOT_ARCH=${1:-90}
export WARP_FILAMENT_AOT_DIR=$PWD/.aotcache
rm -rf "$WARP_FILAMENT_AOT_DIR"
B="python3 -m warp_filament.cli bench --device cpu --runs 8 --steps 20"
python3 bench/onchip_check.py --device cpu --runs 4 --n 30 --steps 20 > /dev/null
python3 bench/onchip_check.py --device cpu --runs 4 --n 30 --steps 20 --precision float32 --solvers chain-onchip > /dev/null
$B --solver chain-fused chain-onchip chain-onchip-f64 chain-onchip-nr chain-fused-r1 > /dev/null
$B --solver chain-fused chain-onchip --precision float32 > /dev/null
$B --solver chain-fused chain-onchip --n 10 100 200 > /dev/null
python3 bench/onchip_ncu.py --device cpu --runs 64 --steps 10 > /dev/null
mkdir -p .device
tar -cJf .device/aot.tar.xz -C "$WARP_FILAMENT_AOT_DIR" .
ls -la .device/aot.tar.xz
find "$WARP_FILAMENT_AOT_DIR" -name "*.cubin" | wc -l
