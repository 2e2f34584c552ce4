"""The numeric model of the rig (:class:`RigModel`) from a :class:`RigConfig`, and the states that
start a run: rigid spin with the liquids at equilibrium, and the release state (docs/model.md,
"Steady spin, release and the fit"). Frames and the state layout: :mod:`rig_sim.layout`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rig_sim import layout as lay
from rig_sim.config import RigConfig
from rig_sim.dynamics import invariants
from rig_sim.equilibrium import Equilibrium, liquid_bodies, reference_frame, solve_equilibrium, tank_centers
from rig_sim.errors import SimulationError
from rig_sim.friction import friction_coefficients
from rig_sim.liquid import RPS_TO_RAD_S
from rig_sim.rotations import matrix_to_quat, rot_x

_invariants = invariants.py_func
"""dynamics.invariants run as plain Python for the few states of a set-up: the same numbers, bit
for bit, and a model is built without waiting for Numba to compile (the rig node's first start)."""

IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)
"""q_1 of a run's start: the B frame coincides with N."""


@dataclass(frozen=True)
class RigModel:
    """Numeric model of the rig (SI units); :attr:`packed` is what the compiled kernels read."""

    space: bool
    gravity: float
    """g [m/s^2] along -Z_N (0 in space)."""
    mass1: float
    """m_1: main body mass [kg]."""
    inertia1: np.ndarray
    """(3, 3) main body inertia about its c.m., B frame [kg m^2]."""
    com1: np.ndarray
    """(3,) main body c.m. relative to O, B frame [m]."""
    mass: np.ndarray
    """(n,) liquid masses [kg]."""
    inertia: np.ndarray
    """(n, 2) liquid inertia about its c.m. in L: transverse I_a and axial I_b [kg m^2]."""
    com_offset: np.ndarray
    """(n,) l_z: liquid c.m. distance from the tank centre along Z_L [m]."""
    center: np.ndarray
    """(n, 3) tank centres relative to O, B frame [m]."""
    frame0: np.ndarray
    """(n, 3, 3) R_L0_to_B of each liquid (columns: X_L0, Y_L0, Z_L0 in B)."""
    fric_s: np.ndarray
    """(n,) sloshing coefficient k_s: tau_s = k_s w_s^(N_s-1) (w_x, w_y, 0) [N m (s/rad)^N_s]."""
    fric_a: np.ndarray
    """(n,) agitation coefficient k_a: tau_a = k_a |w_z|^(N_a-1) w_z e_z [N m (s/rad)^N_a]."""
    exp_s: np.ndarray
    """(n,) N_s."""
    exp_a: np.ndarray
    """(n,) N_a."""
    packed: np.ndarray = field(init=False, repr=False, compare=False)
    """The parameters in the order of :mod:`rig_sim.layout` (read-only)."""

    def __post_init__(self) -> None:
        n = self.n_liquids
        p = np.full(lay.packed_size(n), np.nan)  # an entry left unset shows as NaN
        p[lay.P_SPACE] = float(self.space)
        p[lay.P_GRAVITY] = self.gravity
        p[lay.P_MASS_1] = self.mass1
        p[lay.P_INERTIA_1_B:lay.P_INERTIA_1_B + lay.MATRIX] = self.inertia1.ravel()
        p[lay.P_COM_1_B:lay.P_COM_1_B + lay.VECTOR] = self.com1
        p[lay.P_N_LIQUIDS] = n
        for k in range(n):
            row = lay.row_start(k)
            p[row + lay.ROW_MASS] = self.mass[k]
            p[row + lay.ROW_INERTIA_A], p[row + lay.ROW_INERTIA_B] = self.inertia[k]
            p[row + lay.ROW_COM_OFFSET] = self.com_offset[k]
            p[row + lay.ROW_CENTER_B:row + lay.ROW_CENTER_B + lay.VECTOR] = self.center[k]
            p[row + lay.ROW_R_L0_TO_B:row + lay.ROW_R_L0_TO_B + lay.MATRIX] = self.frame0[k].ravel()
            p[row + lay.ROW_K_S] = self.fric_s[k]
            p[row + lay.ROW_K_A] = self.fric_a[k]
            p[row + lay.ROW_N_S] = self.exp_s[k]
            p[row + lay.ROW_N_A] = self.exp_a[k]
        p.setflags(write=False)
        object.__setattr__(self, "packed", p)

    @property
    def n_liquids(self) -> int:
        return len(self.mass)

    @property
    def state(self) -> lay.StateLayout:
        """Where each quantity sits in this rig's state vector."""
        return lay.StateLayout(self.space, self.n_liquids)


def main_body_inertia(config: RigConfig) -> np.ndarray:
    """(3, 3) main body inertia about its c.m., B frame [kg m^2], from moments and products."""
    ixx, iyy, izz = config.main_body.inertia_kgm2
    ixy, iyz, izx = config.main_body.products_kgm2
    return np.array([[ixx, -ixy, -izx], [-ixy, iyy, -iyz], [-izx, -iyz, izz]])


def build_model(config: RigConfig, equilibrium: Equilibrium | None = None) -> RigModel:
    """Numeric model; liquid reference frames follow the spin axis of ``equilibrium``."""
    equilibrium = equilibrium or solve_equilibrium(config)
    bodies = liquid_bodies(config)
    centers = tank_centers(config)
    fric_s, fric_a = friction_coefficients(config, bodies)
    n = len(bodies)
    return RigModel(
        space=config.is_space,
        gravity=0.0 if config.is_space else config.run.gravity_mps2,
        mass1=config.main_body.mass_kg,
        inertia1=main_body_inertia(config),
        com1=np.array(config.main_body.com_m, dtype=float),
        mass=np.array([b.mass_kg for b in bodies]),
        inertia=np.array([b.inertia_about_com(config.model.inertia_reference) for b in bodies]),
        com_offset=np.array([b.com_offset_m for b in bodies]),
        center=centers,
        frame0=np.array([reference_frame(c, equilibrium.axis_point_m) for c in centers]),
        fric_s=np.array(fric_s),
        fric_a=np.array(fric_a),
        exp_s=np.full(n, config.friction.n_s),
        exp_a=np.full(n, config.friction.n_a),
    )


def rigid_state(model: RigModel, equilibrium: Equilibrium, omega_1_B: np.ndarray) -> np.ndarray:
    """State of the whole system turning rigidly at omega_1_B [rad/s] with the liquids at their
    equilibrium tilt; in space the system c.m. is at rest. Attitude: B = N."""
    state = model.state
    y = np.zeros(state.size)
    y[state.q_1] = IDENTITY_QUAT
    y[state.omega_1_B] = omega_1_B
    for k, tilt in enumerate(equilibrium.tilt_rad):
        y[state.q_L(k)] = matrix_to_quat(rot_x(-tilt))
    if model.space:
        _, _, _, p_N = _invariants(y[None, :], model.packed)
        total = model.mass1 + model.mass.sum()
        y[state.v_O_N] = -p_N[0] / total  # rigid body: shifting v_O shifts every velocity equally
    return y


def rigid_inertia(model: RigModel, equilibrium: Equilibrium) -> np.ndarray:
    """(3, 3) inertia of the whole system frozen at equilibrium, about O (ground) or the system
    c.m. (space), B frame [kg m^2]: its columns are H_B for unit rates about X_1, Y_1, Z_1."""
    columns = [_invariants(rigid_state(model, equilibrium, axis)[None, :], model.packed)[2][0] for axis in np.eye(3)]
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
        raise SimulationError("no transverse rate gives the initial nutation: the system's inertia is "
                              "singular") from None
    if np.hypot(*omega_xy) > spin:
        raise SimulationError(
            f"run.initial_nutation_deg = {config.run.initial_nutation_deg:g} deg needs a transverse rate "
            f"above the spin rate ({np.hypot(*omega_xy):.3g} rad/s)"
        )
    return rigid_state(model, equilibrium, np.array([omega_xy[0], omega_xy[1], spin]))
