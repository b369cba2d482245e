"""Drive protocols: the end speeds as functions of time (effect ``drive.protocol``).

The ends move along x at (1 - a) Bu p(tau) (proximal) and -(1 + a) Bu p(tau) (distal), with
tau = t / t_final and p a dimensionless speed profile; D(tau) = int_0^tau p is the displacement
profile, so the end-to-end shortening is 2 Bu t_final D(tau).  ``protocol_time`` is a fraction of
t_final: the ramp duration, the start of the hold, or the oscillation period.

    constant   p = 1                              (the paper; compiled without the tables)
    ramp       p = min(tau / tr, 1)               (speed ramped up from rest)
    hold       p = 1 for tau < th, then 0         (compress, then hold the ends still)
    oscillate  p = 1 + 2 cos(2 pi tau / tp)       (the ends reverse periodically while the mean
                                                 compression grows; D >= 0.39 tp > 0 after the start)

A drive that brings the ends back to their initial distance would pull the (inextensible, nearly
straight) filament taut with unbounded tension, so every protocol keeps D(tau) > 0 for tau > 0.
"""
from __future__ import annotations

import numpy as np

PROTOCOLS = ("constant", "ramp", "hold", "oscillate")


def speed(protocol: str, tp: float | None, tau: np.ndarray) -> np.ndarray:
    """p(tau), dimensionless, same shape as tau."""
    tau = np.asarray(tau, dtype=np.float64)
    if protocol == "constant":
        return np.ones_like(tau)
    if protocol == "ramp":
        return np.minimum(tau / tp, 1.0)
    if protocol == "hold":
        return np.where(tau < tp, 1.0, 0.0)
    if protocol == "oscillate":
        return 1.0 + 2.0 * np.cos(2.0 * np.pi * tau / tp)
    raise ValueError(f"drive.protocol: unknown protocol {protocol!r}; choose one of {PROTOCOLS}")


def displacement(protocol: str, tp: float | None, tau: np.ndarray) -> np.ndarray:
    """D(tau) = int_0^tau p (exact), same shape as tau; D = tau for the constant drive."""
    tau = np.asarray(tau, dtype=np.float64)
    if protocol == "constant":
        return tau.copy()
    if protocol == "ramp":
        return np.where(tau < tp, 0.5 * tau * tau / tp, tau - 0.5 * tp)
    if protocol == "hold":
        return np.minimum(tau, tp)
    if protocol == "oscillate":
        return tau + tp / np.pi * np.sin(2.0 * np.pi * tau / tp)
    raise ValueError(f"drive.protocol: unknown protocol {protocol!r}; choose one of {PROTOCOLS}")


def max_displacement(protocol: str, tp: float | None) -> float:
    """max over tau in [0, 1] of D(tau): the ends must stay less than a length apart past reversal,
    2 Bu t_final max D < 2."""
    if protocol == "oscillate":
        return float(np.max(displacement(protocol, tp, np.linspace(0.0, 1.0, 20001))) + 1e-6)
    return float(displacement(protocol, tp, np.array(1.0)))
