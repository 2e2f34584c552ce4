"""Invariants of the equations of motion: conservation, the mass matrix, torque-free closed forms."""

import math

import numpy as np
import pytest

from rig_sim import layout
from rig_sim.config import RigConfig, state_entries
from rig_sim.dynamics import derivatives, invariants, mass_matrix_and_forces
from rig_sim.layout import StateLayout
from rig_sim.model import rigid_state
from rig_sim.presets import PRESETS
from rig_sim.rotations import quat_to_matrix
from rig_sim.simulation import Integrator, prepare, simulate

TIGHT = {"solver.rtol": 1e-12, "solver.atol": 1e-14}
NO_FRICTION = {"friction.cstar_a": 0.0, "friction.cstar_s": 0.0}
DISTURBED = {"run.initial_nutation_deg": 2.0, "run.duration_s": 100.0}


def _run(preset, **overrides):
    return simulate(PRESETS[preset].replace({**TIGHT, **DISTURBED, **overrides}))


def _rel_spread(x):
    return float(np.max(np.abs(x - x[0])) / np.max(np.abs(x)))


def test_space_without_friction_conserves_energy_and_momentum():
    r = _run("space", **NO_FRICTION)
    assert _rel_spread(r.energy_j) <= 1e-10
    assert r.h_drift_rel <= 1e-10
    assert np.max(np.abs(r.h_inertial - r.h_inertial[0])) <= 1e-10 * np.linalg.norm(r.h_inertial[0])
    # the liquids really moved: this is not a rigid rotation
    assert np.ptp(r.liquid_euler_rad[:, 0, 0]) > math.radians(0.5)


def test_space_with_friction_conserves_momentum_and_dissipates_energy():
    r = _run("space")
    assert r.h_drift_rel <= 1e-10
    assert np.all(np.diff(r.energy_j) <= 1e-12 * abs(r.energy_j[0]))
    assert r.energy_j[-1] < r.energy_j[0]
    _, _, _, p = invariants(r.states, r.model.packed)
    assert np.max(np.abs(p)) < 1e-9  # the system c.m. stays at rest


def test_ground_without_friction_conserves_energy_and_vertical_momentum():
    """Gravity's torque about the bearing is horizontal: H_z (inertial) is a constant of motion."""
    r = _run("nominal", **NO_FRICTION)
    assert _rel_spread(r.energy_j) <= 1e-10
    assert _rel_spread(r.h_inertial[:, 2]) <= 1e-10
    assert _rel_spread(np.linalg.norm(r.h_inertial, axis=1)) > 1e-6  # while |H| is not conserved


def test_ground_with_friction_never_gains_energy():
    r = _run("cm_above")
    assert np.all(np.diff(r.energy_j) <= 1e-12 * abs(r.energy_j[0]))
    assert _rel_spread(r.h_inertial[:, 2]) <= 1e-10


@pytest.mark.parametrize("preset", ["nominal", "space"])
def test_mass_matrix_is_the_kinetic_energy(preset):
    """1/2 u^T M u equals the kinetic energy summed from the bodies' velocities (computed apart)."""
    config = PRESETS[preset].replace(NO_FRICTION | {"run.gravity_mps2": 0.0})
    _, model, y0 = prepare(config)
    state = model.state
    rng = np.random.default_rng(1)
    y = y0.copy()
    y[state.liquids] += rng.normal(scale=0.3, size=y[state.liquids].size)
    y[state.omega_1_B] += rng.normal(scale=0.5, size=3)
    mat, _ = mass_matrix_and_forces(y, model.packed)
    assert np.allclose(mat, mat.T)
    assert np.all(np.linalg.eigvalsh(mat) > 0)
    speeds = [y[state.omega_1_B]]
    if model.space:
        speeds.append(quat_to_matrix(y[state.q_1]).T @ y[state.v_O_N])  # v_O in B
    speeds += [y[state.omega_rel_L(k)] for k in range(model.n_liquids)]
    u = np.concatenate(speeds)
    energy = invariants(y[None, :], model.packed)[0][0]
    assert 0.5 * u @ mat @ u == pytest.approx(energy, rel=1e-12)


@pytest.mark.parametrize("preset", ["space", "nominal"])
def test_torque_free_axisymmetric_body_nutates_at_closed_form_rate(preset):
    """With near-massless liquid (all liquid forces scale with density) and the c.m. at the
    bearing, the main body is a torque-free symmetric top: in the body frame the transverse rate
    turns at lambda = (I_z - I_t) / I_t * omega_z, and theta_nut stays constant."""
    config = PRESETS[preset].replace(TIGHT | DISTURBED | {"liquid.density_kgm3": 1e-9, "run.duration_s": 20.0})
    r = simulate(config)
    omega = r.states[:, r.model.state.omega_1_B]
    i_t, _, i_z = config.main_body.inertia_kgm2
    expected = (i_z - i_t) / i_t * omega[0, 2]
    phase = np.unwrap(np.arctan2(omega[:, 1], omega[:, 0]))
    measured = np.polyfit(r.t_s, phase, 1)[0]
    assert measured == pytest.approx(expected, rel=1e-6)
    assert _rel_spread(r.theta_nut_rad) < 1e-6


def test_steady_spin_is_a_relative_equilibrium():
    """Released with no disturbance, the liquids stay at the equilibrium tilt solved from the
    amended potential: a check of the equations of motion and the equilibrium against each other."""
    for preset in ("nominal", "water_3rps", "tanks_inside", "space"):
        config = PRESETS[preset].replace(TIGHT)
        equilibrium, model, _ = prepare(config)
        spin = config.run.spin_rps * 2 * math.pi
        y0 = rigid_state(model, equilibrium, np.array([0.0, 0.0, spin]))
        states = Integrator(config, model, y0).advance(np.linspace(0.0, 10.0, 101))
        relative_rates = np.concatenate([states[:, model.state.omega_rel_L(k)] for k in range(model.n_liquids)])
        assert np.max(np.abs(relative_rates)) < 1e-9, preset
        assert np.max(np.abs(derivatives(y0, model.packed)[model.state.omega_1_B])) < 1e-12


def test_integrators_agree():
    base = PRESETS["nominal"].replace({"run.duration_s": 200.0})
    lsoda = simulate(base).fit().t_nut_s
    dop853 = simulate(base.replace({"solver.method": "dop853"})).fit().t_nut_s
    assert lsoda == pytest.approx(dop853, rel=1e-4)


@pytest.mark.parametrize("space", [False, True])
def test_state_layout_tiles_the_state_vector(space):
    """Every entry of y belongs to exactly one named quantity of rig_sim.layout."""
    state = StateLayout(space, 2)
    blocks = [state.q_1, state.omega_1_B] + ([state.v_O_N] if space else [])
    blocks += [block for k in range(2) for block in (state.q_L(k), state.omega_rel_L(k))]
    owners = np.zeros(state.size, dtype=int)
    for block in blocks:
        owners[block] += 1
    assert np.all(owners == 1)
    assert [len(range(state.size)[b]) for b in blocks] == [4, 3] + ([3] if space else []) + [4, 3, 4, 3]
    assert state.size == (10 if space else 7) + 2 * 7  # as the layout docstring states


def test_parameter_layout_tiles_the_packed_array():
    """The header fields and the per-liquid row fields of rig_sim.layout cover their blocks once,
    and a model sets every entry (RigModel starts from NaN)."""
    head = [(layout.P_SPACE, 1), (layout.P_GRAVITY, 1), (layout.P_MASS_1, 1), (layout.P_INERTIA_1_B, 9),
            (layout.P_COM_1_B, 3), (layout.P_N_LIQUIDS, 1)]
    row = [(layout.ROW_MASS, 1), (layout.ROW_INERTIA_A, 1), (layout.ROW_INERTIA_B, 1), (layout.ROW_COM_OFFSET, 1),
           (layout.ROW_CENTER_B, 3), (layout.ROW_R_L0_TO_B, 9), (layout.ROW_K_S, 1), (layout.ROW_K_A, 1),
           (layout.ROW_N_S, 1), (layout.ROW_N_A, 1)]
    for fields, size in ((head, layout.HEAD_SIZE), (row, layout.ROW_SIZE)):
        owners = np.zeros(size, dtype=int)
        for start, length in fields:
            owners[start:start + length] += 1
        assert np.all(owners == 1)
    _, model, _ = prepare(PRESETS["space"])
    p = model.packed
    assert len(p) == layout.HEAD_SIZE + model.n_liquids * layout.ROW_SIZE
    assert np.all(np.isfinite(p))
    assert p[layout.P_N_LIQUIDS] == model.n_liquids and layout.is_space(p)
    second = layout.row_start(1)
    assert p[second + layout.ROW_MASS] == model.mass[1]
    assert np.array_equal(p[second + layout.ROW_R_L0_TO_B:second + layout.ROW_R_L0_TO_B + 9], model.frame0[1].ravel())


@pytest.mark.parametrize("preset", ["nominal", "space"])
@pytest.mark.parametrize("tank_count", [1, 2])
def test_the_configurations_state_count_is_the_layouts(preset, tank_count):
    """rig_sim.config.state_entries (the memory check's Numba-free count) is the length of the
    release state and of rig_sim.layout's state vector."""
    config = RigConfig.from_dict({"tank_count": tank_count}, base=PRESETS[preset])
    _, _, y0 = prepare(config)
    assert state_entries(config) == y0.size == StateLayout(config.is_space, tank_count).size
