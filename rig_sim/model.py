"""From a :class:`RigConfig` to the numeric :class:`RigModel`, the liquids' relative equilibrium at
steady spin and the release state (paper-notes.md, "Release and the nutation angle")."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from rig_sim.config import RigConfig
from rig_sim.dynamics import RigModel, invariants
from rig_sim.errors import ConfigError, SimulationError
from rig_sim.liquid import RPS_TO_RAD_S, LiquidBody, liquid_body, shape_functions
from rig_sim.rotations import matrix_to_quat, rot_x

UNIT_LEVER_M = 1.0
"""Lever arm of the ``paper_results`` friction convention: Eq. (9b) without R, times 1 m."""
AXIS_ITERATIONS = 50
"""Fixed-point iterations for the spin axis through the system c.m. (space)."""
AXIS_TOLERANCE_M = 1e-15


@dataclass(frozen=True)
class Equilibrium:
    """Relative equilibrium of each liquid at steady spin (paper-notes.md, Sec. IV.A)."""

    tilt_rad: tuple[float, ...]
    """alpha_k: liquid c.m. below the radially outward horizontal [rad]."""
    axis_point_m: tuple[float, float]
    """(x, y) of the spin axis in the body frame: the bearing (ground) or the system c.m. (space)."""

    @property
    def q_x_deg(self) -> tuple[float, ...]:
        """The paper's q_kx = -alpha_k [deg] (e.g. -18.11 deg, nominal)."""
        return tuple(-math.degrees(a) for a in self.tilt_rad)


def liquid_bodies(config: RigConfig) -> list[LiquidBody]:
    return [liquid_body(t.radius_m, t.fill_height_m, config.liquid.density_kgm3) for t in config.tanks]


def tank_centers(config: RigConfig) -> np.ndarray:
    """(n, 3) tank centres relative to the bearing point O, body frame [m]."""
    offset = np.array(config.main_body.com_m) if config.model.tank_reference == "main_body_cm" else np.zeros(3)
    return np.array([np.array(t.center_m) + offset for t in config.tanks])


def main_body_inertia(config: RigConfig) -> np.ndarray:
    ixx, iyy, izz = config.main_body.inertia_kgm2
    ixy, iyz, izx = config.main_body.products_kgm2
    return np.array([[ixx, -ixy, -izx], [-ixy, iyy, -iyz], [-izx, -iyz, izz]])


def reference_frame(center: np.ndarray, axis_point: np.ndarray) -> np.ndarray:
    """L0 -> body-1 rotation: Z_L0 radially outward from the spin axis, X_L0 = Z_L0 x Z_1
    (horizontal, tangential), Y_L0 = -Z_1. The paper's q_x then tilts the liquid vertically."""
    radial = np.array([center[0] - axis_point[0], center[1] - axis_point[1], 0.0])
    if np.linalg.norm(radial) < AXIS_TOLERANCE_M ** 0.5:
        raise ConfigError(f"a tank centre {tuple(center)} m lies on the spin axis: its liquid has no outward direction")
    z_l = radial / np.linalg.norm(radial)
    x_l = np.cross(z_l, [0.0, 0.0, 1.0])
    y_l = np.cross(z_l, x_l)
    return np.column_stack([x_l, y_l, z_l])


def _tilt(body: LiquidBody, inertia: tuple[float, float], radius_from_axis: float, spin: float,
          gravity: float) -> float:
    """alpha solving m l (W^2 (r0 + l cos a) sin a - g cos a) = (I_b - I_a) W^2 sin a cos a."""
    if gravity == 0.0:
        return 0.0
    m, l = body.mass_kg, body.com_offset_m
    i_a, i_b = inertia

    def residual(a: float) -> float:
        return (m * l * (spin**2 * (radius_from_axis + l * math.cos(a)) * math.sin(a) - gravity * math.cos(a))
                - (i_b - i_a) * spin**2 * math.sin(a) * math.cos(a))

    return brentq(residual, 0.0, math.pi / 2.0, xtol=1e-15)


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


def _system_com(config, bodies, centers, tilts, axis) -> np.ndarray:
    total = config.main_body.mass_kg
    moment = config.main_body.mass_kg * np.array(config.main_body.com_m)
    for body, center, tilt in zip(bodies, centers, tilts):
        frame = reference_frame(center, axis)
        moment += body.mass_kg * (center + body.com_offset_m * (frame @ rot_x(-tilt))[:, 2])
        total += body.mass_kg
    return moment / total


def build_model(config: RigConfig, equilibrium: Equilibrium | None = None) -> RigModel:
    """Numeric model; liquid reference frames follow the spin axis of ``equilibrium``."""
    equilibrium = equilibrium or solve_equilibrium(config)
    spin = config.run.spin_rps * RPS_TO_RAD_S
    bodies = liquid_bodies(config)
    centers = tank_centers(config)
    lever = {"paper_results": UNIT_LEVER_M}
    fric = config.friction
    fric_s, fric_a, inertia = [], [], []
    for body, tank in zip(bodies, config.tanks):
        s, a = shape_functions(tank.radius_m, tank.fill_height_m, config.model.shape_functions)
        arm = lever.get(config.model.friction_torque, tank.radius_m)
        force0 = body.mass_kg * tank.radius_m * spin**2  # Eq. (11)
        fric_s.append(force0 * fric.cstar_s * s * arm / spin**fric.n_s)
        fric_a.append(force0 * fric.cstar_a * a * arm / spin**fric.n_a)
        i_t, i_ax = body.inertia_about_com(config.model.inertia_reference)
        inertia.append((i_t, i_ax))
    n = len(bodies)
    return RigModel(
        space=config.is_space,
        gravity=0.0 if config.is_space else config.run.gravity_mps2,
        mass1=config.main_body.mass_kg,
        inertia1=main_body_inertia(config),
        com1=np.array(config.main_body.com_m, dtype=float),
        mass=np.array([b.mass_kg for b in bodies]),
        inertia=np.array(inertia),
        com_offset=np.array([b.com_offset_m for b in bodies]),
        center=centers,
        frame0=np.array([reference_frame(c, equilibrium.axis_point_m) for c in centers]),
        fric_s=np.array(fric_s),
        fric_a=np.array(fric_a),
        exp_s=np.full(n, fric.n_s),
        exp_a=np.full(n, fric.n_a),
    )


def rigid_state(model: RigModel, equilibrium: Equilibrium, omega1: np.ndarray) -> np.ndarray:
    """State of the whole system turning rigidly at omega1 (body frame) with the liquids at their
    equilibrium tilt; in space the system c.m. is at rest. Attitude: body frame = inertial frame."""
    y = np.zeros(model.n_states)
    y[0] = 1.0
    y[4:7] = omega1
    for k, tilt in enumerate(equilibrium.tilt_rad):
        o = model.liquid_offset + 7 * k
        y[o:o + 4] = matrix_to_quat(rot_x(-tilt))
    if model.space:
        _, _, _, p = invariants(y[None, :], model.packed)
        total = model.mass1 + model.mass.sum()
        y[7:10] = -p[0] / total  # rigid body: shifting v_O shifts every velocity equally
    return y


def rigid_inertia(model: RigModel, equilibrium: Equilibrium) -> np.ndarray:
    """(3, 3) inertia of the whole system frozen at equilibrium, about O (ground) or the system
    c.m. (space), body frame [kg m^2]: its columns are H for unit rates about X_1, Y_1, Z_1."""
    columns = [invariants(rigid_state(model, equilibrium, axis)[None, :], model.packed)[2][0] for axis in np.eye(3)]
    return np.column_stack(columns)


def release_state(config: RigConfig, model: RigModel, equilibrium: Equilibrium) -> np.ndarray:
    """Release: rigid spin omega_sp about Z_1 plus the transverse rate (omega_x, omega_y) that puts
    H in the X_1-Z_1 plane at theta_nut(0) = run.initial_nutation_deg from Z_1. For a rig symmetric
    about Z_1 (every preset) omega_y = 0: the paper's transverse rate about X_1."""
    spin = config.run.spin_rps * RPS_TO_RAD_S
    t = math.tan(math.radians(config.run.initial_nutation_deg))
    inertia = rigid_inertia(model, equilibrium)
    # H = I omega with omega = (w_x, w_y, spin): H_x = t H_z and H_y = 0 are linear in (w_x, w_y).
    lhs = np.array([inertia[0, :2] - t * inertia[2, :2], inertia[1, :2]])
    rhs = -spin * np.array([inertia[0, 2] - t * inertia[2, 2], inertia[1, 2]])
    try:
        omega_xy = np.linalg.solve(lhs, rhs)
    except np.linalg.LinAlgError:
        raise SimulationError("no transverse rate gives the initial nutation: the system's inertia is singular") from None
    if np.hypot(*omega_xy) > spin:
        raise SimulationError(
            f"run.initial_nutation_deg = {config.run.initial_nutation_deg:g} deg needs a transverse rate "
            f"above the spin rate ({np.hypot(*omega_xy):.3g} rad/s)"
        )
    return rigid_state(model, equilibrium, np.array([omega_xy[0], omega_xy[1], spin]))
