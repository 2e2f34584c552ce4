"""Liquid in a spherical tank: inertia (Eq. 1), friction shape functions (Eq. 10), plate-flow
estimate of C* (Eq. 22) and its spin-rate scaling (Eq. 25). SI units throughout."""

from __future__ import annotations

import math
from dataclasses import dataclass

RPS_TO_RAD_S = 2.0 * math.pi
"""Angular rate of one revolution per second [rad/s per rev/s]."""


@dataclass(frozen=True)
class LiquidBody:
    """Mass properties of the liquid in one tank (Eq. 1).

    ``inertia_a_kgm2`` and ``inertia_b_kgm2`` are Eqs. (1d)-(1e): the transverse and axial moments
    of inertia about the **tank centre**. ``com_offset_m`` is l_z (Eq. 1f), the distance from the
    tank centre to the liquid's c.m. along the liquid's symmetry axis Z_L.
    """

    mass_kg: float
    inertia_a_kgm2: float
    inertia_b_kgm2: float
    com_offset_m: float

    def inertia_about_com(self, reference: str) -> tuple[float, float]:
        """(I_transverse, I_axial) used as the body's inertia about its c.m. [kg m^2].

        ``paper`` uses Eqs. (1d)-(1e) unchanged (reproduces the paper); ``center_of_mass`` applies
        the parallel-axis shift m l_z^2 to the transverse axes (physically consistent).
        """
        if reference == "paper":
            return self.inertia_a_kgm2, self.inertia_b_kgm2
        if reference == "center_of_mass":
            shift = self.mass_kg * self.com_offset_m**2
            return self.inertia_a_kgm2 - shift, self.inertia_b_kgm2
        raise ValueError(f"unknown inertia reference {reference!r}")


def liquid_body(radius_m: float, fill_height_m: float, density_kgm3: float) -> LiquidBody:
    """Eq. (1): spherical cap of height H (0 < H < 2R) in a sphere of radius R."""
    r, h, rho = radius_m, fill_height_m, density_kgm3
    mass = math.pi / 3.0 * rho * h**2 * (3.0 * r - h)

    def bracket(poly):
        return poly(-r + h) - poly(-r)

    inertia_a = math.pi * rho / 60.0 * bracket(lambda z: z * (15 * r**4 + 10 * r**2 * z**2 - 9 * z**4))
    inertia_b = math.pi * rho / 30.0 * bracket(lambda z: z * (15 * r**4 - 10 * r**2 * z**2 + 3 * z**4))
    com_offset = 3.0 * (2.0 * r - h) ** 2 / (4.0 * (3.0 * r - h))
    return LiquidBody(mass, inertia_a, inertia_b, com_offset)


def cos_theta0(radius_m: float, fill_height_m: float) -> float:
    """Eq. (10e): cos of the wetted cap's half-angle, (R - H)/R."""
    return (radius_m - fill_height_m) / radius_m


def shape_functions(radius_m: float, fill_height_m: float, kind: str) -> tuple[float, float]:
    """(s(H), a(H)): sloshing and agitation friction-torque shape functions.

    ``paper`` is Eq. (10c)-(10d) as printed (s = -1, a = -2 at H = R); ``integrated`` is Eqs. (7)-(8)
    integrated over the wetted cap (s = a = -4/3 at H = R; both vanish as H -> 0).
    """
    c = cos_theta0(radius_m, fill_height_m)
    if kind == "paper":
        return c**3 + c - 1.0, 2.0 * (-(c**3) + c - 1.0)
    if kind == "integrated":
        return -(4.0 / 3.0 - c - c**3 / 3.0), -2.0 * (2.0 / 3.0 - c + c**3 / 3.0)
    raise ValueError(f"unknown shape-function kind {kind!r}")


def paper_shape_min_fill_ratio() -> float:
    """Fill ratio H/R below which the printed s(H) turns non-negative (root of c^3 + c - 1 = 0)."""
    # Cardano's formula for the single real root of c^3 + c - 1 = 0.
    disc = math.sqrt(0.25 + 1.0 / 27.0)
    c = math.cbrt(0.5 + disc) + math.cbrt(0.5 - disc)
    return 1.0 - c


def plate_flow_cstar(
    radius_m: float,
    fill_height_m: float,
    kinematic_viscosity_m2s: float,
    slosh_rad_s: float,
    spin_rad_s: float,
) -> float:
    """Eq. (22): C* from laminar flow over an oscillating plate (N = 1), dimensionless."""
    ratio = fill_height_m / radius_m
    return (
        3.0
        / (ratio**2 * (3.0 - ratio))
        * math.sqrt(slosh_rad_s * kinematic_viscosity_m2s)
        / (radius_m * spin_rad_s)
    )


EQ25_EXPONENT = 0.5
"""k of C* ~ spin^-k: Eq. (25), when the slosh frequency scales with the spin (Eq. 22)."""


def scale_cstar_to_spin(cstar: float, from_spin_rps: float, to_spin_rps: float,
                        exponent: float = EQ25_EXPONENT) -> float:
    """C* at another spin rate, C* ~ spin^-exponent (Eq. 25 by default)."""
    return cstar * (from_spin_rps / to_spin_rps) ** exponent
