"""The kernel choice (``warp_filament.variants``) against the measurement it comes from: the side-by-side
bench of the candidates on one H100 (docs/gpu/h100_candidates/final_n_*.json: N = 10, 30, 100, 200, batch 1e5,
the carried test).  Where the measured on-chip kernel (mid-global-t: float32 solve in fp64) beats the
fused chain in global memory, ``auto`` must pick "onchip" on CUDA, elsewhere "global"; the CPU takes
the unfused chain, and effects the fused sweep cannot take, the dense solver, their own."""
import json
from pathlib import Path

import pytest

from warp_filament import effects, variants

DOCS = Path(__file__).resolve().parent.parent / "docs" / "gpu" / "h100_candidates"
ONCHIP = {"float64": "chain-onchip-midgt-s32", "float32": "chain-onchip-midgt"}   # the kept on-chip kernel


def _measured_winners(precision):
    """{N: "onchip" | "global"}: the faster of the kept on-chip kernel and the fused global chain."""
    rows = json.loads((DOCS / f"final_n_{precision[-2:] == '64' and 'fp64' or 'fp32'}.json").read_text())
    speed = {(r["solver"], r["n"]): r["filament_steps_per_s"] for r in rows if r["runs"] == 100000}
    ns = sorted({n for _, n in speed})
    return {n: "onchip" if speed[(ONCHIP[precision], n)] > speed[("chain-fused", n)] else "global" for n in ns}


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_auto_picks_the_measured_winner_on_cuda(precision):
    on = effects.switches(clamp_on=False, forces=True)
    winners = _measured_winners(precision)
    assert set(winners) == {10, 30, 100, 200}
    for n, best in winners.items():
        assert variants.choose("auto", device="cuda", n=n, precision=precision, solver="chain", on=on) == best, n


def test_cpu_effects_dense_and_forced_variants():
    plain = effects.switches(clamp_on=True, forces=True)
    flow = effects.switches(clamp_on=False, forces=True, flow=((0.0, 1.0), (0.0, 0.0)))
    assert variants.choose("auto", device="cpu", n=30, precision="float64", solver="chain", on=plain) == "unfused"
    assert variants.choose("auto", device="cuda", n=30, precision="float64", solver="dense", on=plain) == "dense"
    assert variants.choose("auto", device="cuda", n=30, precision="float64", solver="chain", on=flow) == "unfused"
    assert variants.choose("onchip", device="cpu", n=30, precision="float64", solver="chain", on=plain) == "onchip"
    assert variants.choose("global", device="cuda", n=30, precision="float32", solver="chain", on=plain) == "global"
    # the table's boundary: a block of ONCHIP_MIN_BLOCK runs fits up to N = 100 in shared memory
    assert variants.onchip_fits(100, "float64") and not variants.onchip_fits(101, "float64")
