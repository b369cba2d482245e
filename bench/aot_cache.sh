#!/usr/bin/env bash
# Prepare, on a machine without a GPU, the CUDA kernel cache that bench/gpu_session.sh loads on the
# GPU machine instead of compiling each kernel variant there (25-35 s per module).  Runs the CPU
# version of every GPU part at toy sizes with WARP_FILAMENT_AOT_ARCH set (engine.precompile), so the
# variants are exactly those the parts build, and packs .device/aot.tar.xz.
#   usage: bash bench/aot_cache.sh [ARCH]      (90: H100 / H200)
set -eu
export WARP_FILAMENT_AOT_ARCH=${1:-90}
export WARP_FILAMENT_AOT_DIR=$PWD/.aotcache
rm -rf "$WARP_FILAMENT_AOT_DIR"
b() { python3 -m warp_filament.cli bench --device cpu --runs 8 --steps 20 "$@" > /dev/null; }
b --solver chain chain-unfused dense
b --solver chain chain-unfused dense --precision float32
b --solver chain --n 10 100 200
python3 -m warp_filament.cli run sweeps/demo.toml --out /tmp/aot_demo.h5 --device cpu --overwrite > /dev/null
printf '[integrator]\nscheme = "bdf3"\nsteps = 200\n[output]\ntimes = 11\n[sweep]\nruns_per_point = 1\n[sweep.axes]\nbu = [1.0, 10.0]\n' > /tmp/aot_sweep.toml
rm -rf /tmp/aot_sweep && python3 -m warp_filament.cli sweep /tmp/aot_sweep.toml --out /tmp/aot_sweep --device cpu > /dev/null 2>&1
python3 bench/effects_cost.py --runs 2 --steps 20 --repeat 1 > /dev/null
python3 bench/work_precision.py --bu 10 --clamp 0 100 --batch 1 --no-scipy --refs out/wp_refs.npz \
    --csv /tmp/aot_wp.csv --png /tmp/aot_wp.png > /dev/null
python3 bench/statistics_accuracy.py --bu 10 --runs 2 --steps 2000 --fp32-steps 2000 > /dev/null
python3 -m pytest -q -x tests/test_stability.py tests/test_physics.py -k "not cuda" > /dev/null
python3 bench/stability.py --device cpu --no-scan --no-n200 --out /tmp/aot_stab.md > /dev/null
mkdir -p .device
tar -cJf .device/aot.tar.xz -C "$WARP_FILAMENT_AOT_DIR" .
ls -la .device/aot.tar.xz
find "$WARP_FILAMENT_AOT_DIR" -name "*.cubin" | wc -l
