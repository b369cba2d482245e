# The solvers of issue 12's side-by-side table, fp64 state and fp32: parts final12 and final12min of
# bench/gpu_session.sh, whose kernels bench/aot_cache.sh builds ahead of time (sourced by both).
TABLE_S64="chain-fused chain-onchip-nr chain-onchip-leangt chain-onchip-leangt-s32 chain-onchip-midgt-s32 chain-onchip-slimgt-s32"
TABLE_S32="chain-fused chain-onchip-nr chain-onchip-leangt chain-onchip-midgt chain-onchip-slimgt chain-onchip-thingt"
