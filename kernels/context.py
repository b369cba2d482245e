"""Compile-time context of one kernel variant: N, the scalar type, the constants of the
discretisation and the effect switches, shared by every term, solver and kernel factory.

Every factory (``terms.*.make_*``, ``solvers.*.make_*``, ``newton.make_newton``) takes a ``Ctx``
and returns a namespace of ``wp.func``s built in a closure over these Python values, so that an
effect that is off is not compiled (``wp.static`` branches on the switches).  Factory names are
distinct because Warp keys a function by its qualified name within a module.
"""
from __future__ import annotations

from types import SimpleNamespace

import warp as wp


class Ctx:
    """Constants of a variant.  n: segments; precision: "float64" / "float32"; module: the Warp
    module of the variant (``builder.variant_module``); switches: the ``builder.build`` keywords
    (clamp, protocol, forces, free, flow, thermal, contact, solver, ...).  Lengths in units of L
    (h = 1 / n), times in tau = eta_perp L^4 / E_b."""

    def __init__(self, n: int, precision: str, module, **switches):
        self.n, self.precision, self.module = n, precision, module
        self.sw = SimpleNamespace(**switches)
        f64 = precision == "float64"
        S = self.S = wp.float64 if f64 else wp.float32
        self.V2 = wp.vec2d if f64 else wp.vec2f
        self.V4 = wp.vec4d if f64 else wp.vec4f
        self.h = S(1.0 / n)
        self.half, self.third = S(0.5), S(1.0 / 3.0)
        self.zero, self.one, self.two = S(0.0), S(1.0), S(2.0)
        self.tiny = S(1e-300) if f64 else S(1e-30)
        self.isq12 = S(1.0 / 12.0 ** 0.5)

    def consts(self):
        """(S, V2, V4, n, h, half, third, zero, one, two) for a factory's closure."""
        return self.S, self.V2, self.V4, self.n, self.h, self.half, self.third, self.zero, self.one, self.two
