"""Relative equilibrium of the liquids at steady spin (docs/model.md, "Steady spin, release and the fit"; Sec. IV.A)
and the geometry it fixes: tank centres and each liquid's reference frame L0."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from rig_sim.config import RigConfig
from rig_sim.errors import ConfigError
from rig_sim.liquid import RPS_TO_RAD_S, LiquidBody, liquid_body
from rig_sim.rotations import rot_x

AXIS_ITERATIONS = 50
"""Fixed-point iterations for the spin axis through the system c.m. (space)."""
AXIS_TOLERANCE_M = 1e-15
"""Convergence of that iteration [m]; its square root is the closest a tank centre may lie to the
spin axis (the radial direction is undefined there)."""
TILT_XTOL_RAD = 1e-15
"""Absolute tolerance of the tilt root [rad] (Brent's method also stops at 4 eps |alpha|)."""


@dataclass(frozen=True)
class Equilibrium:
    """Relative equilibrium of each liquid at steady spin (docs/model.md; Sec. IV.A)."""

    tilt_rad: tuple[float, ...]
    """alpha_k: liquid c.m. below the radially outward horizontal [rad]."""
    axis_point_m: tuple[float, float]
    """(x, y) of the spin axis in the B frame [m]: the bearing (ground) or the system c.m. (space)."""

    @property
    def q_x_deg(self) -> tuple[float, ...]:
        """The paper's q_kx = -alpha_k [deg] (e.g. -18.11 deg, nominal)."""
        return tuple(-math.degrees(a) for a in self.tilt_rad)


def liquid_bodies(config: RigConfig) -> list[LiquidBody]:
    """Eq. (1) mass properties of the liquid in each tank."""
    return [liquid_body(t.radius_m, t.fill_height_m, config.liquid.density_kgm3) for t in config.tanks]


def tank_centers(config: RigConfig) -> np.ndarray:
    """(n, 3) tank centres relative to the bearing point O, B frame [m]."""
    offset = np.array(config.main_body.com_m) if config.model.tank_reference == "main_body_cm" else np.zeros(3)
    return np.array([np.array(t.center_m) + offset for t in config.tanks])


def reference_frame(center_B: np.ndarray, axis_point_B: np.ndarray | tuple[float, float]) -> np.ndarray:
    """R_L0_to_B (columns X_L0, Y_L0, Z_L0 in B) of the tank at center_B: Z_L0 radially outward
    from the spin axis through axis_point_B, X_L0 = Z_L0 x Z_1 (horizontal, tangential),
    Y_L0 = -Z_1. The paper's q_x then tilts the liquid vertically."""
    radial = np.array([center_B[0] - axis_point_B[0], center_B[1] - axis_point_B[1], 0.0])
    if np.linalg.norm(radial) < AXIS_TOLERANCE_M ** 0.5:
        raise ConfigError(f"a tank centre {tuple(center_B)} m lies on the spin axis: its liquid has no outward "
                          "direction")
    z_l = radial / np.linalg.norm(radial)
    x_l = np.cross(z_l, [0.0, 0.0, 1.0])
    y_l = np.cross(z_l, x_l)
    return np.column_stack([x_l, y_l, z_l])


def _tilt(body: LiquidBody, inertia: tuple[float, float], radius_from_axis: float, spin: float,
          gravity: float) -> float:
    """alpha [rad] solving m l (W^2 (r0 + l cos a) sin a - g cos a) = (I_b - I_a) W^2 sin a cos a
    on [0, pi/2] (W = spin [rad/s], r0 = radius_from_axis [m], g = gravity [m/s^2])."""
    if gravity == 0.0:
        return 0.0
    from scipy.optimize import brentq  # here, not at import: scipy.optimize takes ~0.4 s to import

    m, l_z = body.mass_kg, body.com_offset_m
    i_a, i_b = inertia

    def residual(a: float) -> float:
        return (m * l_z * (spin**2 * (radius_from_axis + l_z * math.cos(a)) * math.sin(a) - gravity * math.cos(a))
                - (i_b - i_a) * spin**2 * math.sin(a) * math.cos(a))

    return cast(float, brentq(residual, 0.0, math.pi / 2.0, xtol=TILT_XTOL_RAD))  # full_output=False: the root


def solve_equilibrium(config: RigConfig) -> Equilibrium:
    """Tilt of every liquid at steady spin omega_sp about Z_1 (through the bearing on the ground,
    through the system c.m. in space, found by fixed-point iteration)."""
    spin = config.run.spin_rps * RPS_TO_RAD_S
    gravity = 0.0 if config.is_space else config.run.gravity_mps2
    bodies = liquid_bodies(config)
    centers = tank_centers(config)

    def tilts_about(axis: np.ndarray) -> list[float]:
        return [_tilt(body, body.inertia_about_com(config.model.inertia_reference),
                      float(np.hypot(center[0] - axis[0], center[1] - axis[1])), spin, gravity)
                for body, center in zip(bodies, centers, strict=True)]

    axis = np.zeros(2)
    tilts = tilts_about(axis)
    for _ in range(AXIS_ITERATIONS if config.is_space else 0):
        new_axis = _system_com(config, bodies, centers, tilts, axis)[:2]
        converged = np.max(np.abs(new_axis - axis)) < AXIS_TOLERANCE_M
        axis = new_axis
        tilts = tilts_about(axis)
        if converged:
            break
    return Equilibrium(tuple(tilts), (float(axis[0]), float(axis[1])))


def _system_com(config: RigConfig, bodies: list[LiquidBody], centers: np.ndarray, tilts: list[float],
                axis: np.ndarray) -> np.ndarray:
    """System c.m. relative to O, B frame [m], with the liquids tilted by ``tilts`` about ``axis``."""
    total = config.main_body.mass_kg
    moment = config.main_body.mass_kg * np.array(config.main_body.com_m)
    for body, center, tilt in zip(bodies, centers, tilts, strict=True):
        frame = reference_frame(center, axis)
        moment += body.mass_kg * (center + body.com_offset_m * (frame @ rot_x(-tilt))[:, 2])
        total += body.mass_kg
    return moment / total
