"""From physical units to the buckling number, and back (SI units throughout).

The paper defines (Sec. 2, below its Eq. (2))

    Bu = eta_perp L^3 V_p / E_b,

with eta_perp the perpendicular resistive-force coefficient (drag per unit length per unit speed,
N s m^-2 = Pa s), L the filament length (m), E_b the bending stiffness (N m^2) and V_p the drive
speed of each end (m/s).  The paper takes eta_perp directly as an input (Table 1 lists it in Pa s);
it uses no slender-body log factor, so none is applied here.

The engine's units (docs model.md): length L, time tau = eta_perp L^4 / E_b, force E_b / L^2.

Table 1 from its own inputs (``TABLE1``; ``table1_rows`` does the arithmetic):

* short microtubule: 5e-3 * (6e-6)^3 * 2e-6 / 1e-23 = 0.216 (the paper prints 0.21);
* human sperm: 0.14 * (55e-6)^3 * 5e-6 / 1.2e-21 = 97.0, not the printed 126.  126 is what
  L = 60 um gives (0.14 * (60e-6)^3 * 5e-6 / 1.2e-21 = 126.0); with L = 55 um it would take
  V_p = 6.49 um/s or eta_perp = 0.182 Pa s.
"""
from __future__ import annotations

from typing import NamedTuple


class Table1Case(NamedTuple):
    """One column of the paper's Table 1 (SI units) and the Bu it prints."""
    name: str
    length: float        # m
    eta_perp: float      # Pa s
    stiffness: float     # N m^2
    speed: float         # m/s
    bu_printed: float


TABLE1 = (
    Table1Case("human sperm, high viscosity", 55e-6, 0.14, 1.2e-21, 5e-6, 126.0),
    Table1Case("short microtubule, low viscosity", 6e-6, 5e-3, 1.0e-23, 2e-6, 0.21),
)


def _positive(**values) -> None:
    for k, v in values.items():
        if not (float(v) > 0.0):
            raise ValueError(f"{k} must be > 0 (SI units), got {v!r}")


def buckling_number(length: float, eta_perp: float, stiffness: float, speed: float) -> float:
    """Bu = eta_perp L^3 V_p / E_b (dimensionless).

    length L (m), eta_perp (Pa s = N s m^-2, drag per length per speed), stiffness E_b (N m^2),
    speed V_p (m/s, the speed of each end for a = 0)."""
    _positive(length=length, eta_perp=eta_perp, stiffness=stiffness, speed=speed)
    return float(eta_perp) * float(length) ** 3 * float(speed) / float(stiffness)


def relaxation_time(length: float, eta_perp: float, stiffness: float) -> float:
    """The engine's time unit tau = eta_perp L^4 / E_b (s)."""
    _positive(length=length, eta_perp=eta_perp, stiffness=stiffness)
    return float(eta_perp) * float(length) ** 4 / float(stiffness)


def force_unit(length: float, stiffness: float) -> float:
    """The engine's force unit E_b / L^2 (N)."""
    _positive(length=length, stiffness=stiffness)
    return float(stiffness) / float(length) ** 2


def length_for_bu(bu: float, eta_perp: float, stiffness: float, speed: float) -> float:
    """The length L (m) that gives ``bu`` with the other inputs: (Bu E_b / (eta_perp V_p))^(1/3)."""
    _positive(bu=bu, eta_perp=eta_perp, stiffness=stiffness, speed=speed)
    return (float(bu) * float(stiffness) / (float(eta_perp) * float(speed))) ** (1.0 / 3.0)


def table1_rows() -> list[dict]:
    """Table 1 recomputed: per case its inputs, the Bu they give, the printed Bu, their ratio and
    the length that would give the printed Bu (all SI)."""
    rows = []
    for c in TABLE1:
        bu = buckling_number(c.length, c.eta_perp, c.stiffness, c.speed)
        rows.append(dict(name=c.name, length=c.length, eta_perp=c.eta_perp, stiffness=c.stiffness,
                         speed=c.speed, bu=bu, bu_printed=c.bu_printed, ratio=bu / c.bu_printed,
                         length_for_printed=length_for_bu(c.bu_printed, c.eta_perp, c.stiffness, c.speed)))
    return rows


def describe(length: float, eta_perp: float, stiffness: float, speed: float) -> str:
    """The lines ``warp-filament units`` prints: Bu, tau, the force unit, the paper's final time."""
    bu = buckling_number(length, eta_perp, stiffness, speed)
    tau = relaxation_time(length, eta_perp, stiffness)
    return "\n".join([
        f"Bu = eta_perp L^3 V_p / E_b = {eta_perp:.4g} * ({length:.4g})^3 * {speed:.4g} / {stiffness:.4g} = {bu:.4g}",
        f"tau = eta_perp L^4 / E_b = {tau:.4g} s   (engine time unit)",
        f"E_b / L^2 = {force_unit(length, stiffness):.4g} N   (engine force unit)",
        f"paper's final time 0.9 / Bu = {0.9 / bu:.4g} tau = {0.9 / bu * tau:.4g} s "
        f"(= 0.9 L / V_p, ends displaced 1.8 L in all)",
    ])
