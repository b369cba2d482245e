"""Table 1 of the paper: Bu = eta_perp L^3 V_p / E_b from its own inputs, and the units CLI."""
import pytest

from warp_filament import cli
from warp_filament.units import (TABLE1, buckling_number, length_for_bu, relaxation_time, table1_rows)


def test_table1_microtubule_bu_from_its_inputs():
    mt = TABLE1[1]
    bu = buckling_number(mt.length, mt.eta_perp, mt.stiffness, mt.speed)
    assert bu == pytest.approx(0.216, rel=1e-12)          # 5e-3 * 216e-18 * 2e-6 / 1e-23
    assert abs(bu - mt.bu_printed) < 0.01                  # the printed 0.21, to its two digits


def test_table1_sperm_bu_is_97_not_126_and_126_needs_60_um():
    sp = TABLE1[0]
    bu = buckling_number(sp.length, sp.eta_perp, sp.stiffness, sp.speed)
    assert bu == pytest.approx(0.14 * 55e-6**3 * 5e-6 / 1.2e-21, rel=1e-12)
    assert bu == pytest.approx(97.05, abs=0.01)            # not the printed 126
    assert buckling_number(60e-6, sp.eta_perp, sp.stiffness, sp.speed) == pytest.approx(126.0, rel=1e-12)
    row = table1_rows()[0]
    assert row["length_for_printed"] == pytest.approx(60e-6, rel=1e-12)
    assert row["ratio"] == pytest.approx(97.05 / 126, abs=1e-4)


def test_bu_scalings_and_inverse():
    base = buckling_number(1e-5, 1e-2, 1e-22, 1e-6)
    assert buckling_number(2e-5, 1e-2, 1e-22, 1e-6) == pytest.approx(8 * base)
    assert buckling_number(1e-5, 1e-2, 2e-22, 1e-6) == pytest.approx(base / 2)
    assert length_for_bu(base, 1e-2, 1e-22, 1e-6) == pytest.approx(1e-5)
    # Bu = V_p / (L / tau): the drive speed over the relaxation speed
    assert base == pytest.approx(1e-6 / (1e-5 / relaxation_time(1e-5, 1e-2, 1e-22)))
    with pytest.raises(ValueError):
        buckling_number(-1e-5, 1e-2, 1e-22, 1e-6)


def test_units_cli_prints_bu(capsys):
    assert cli.main(["units", "--length", "6e-6", "--viscosity", "5e-3", "--stiffness", "1e-23",
                     "--speed", "2e-6"]) == 0
    assert "= 0.216" in capsys.readouterr().out
    assert cli.main(["units", "--table1"]) == 0
    out = capsys.readouterr().out
    assert "97.05" in out and "60 um" in out
    assert cli.main(["units", "--length", "6e-6"]) == 2
