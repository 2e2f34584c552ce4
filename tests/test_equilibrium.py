"""Relative equilibrium of the liquids (Sec. IV.A, V) and the basic slosh frequency."""

import math

import pytest

from rig_sim.dynamics import invariants
from rig_sim.equilibrium import solve_equilibrium
from rig_sim.model import release_state
from rig_sim.presets import PRESETS
from rig_sim.simulation import nutation_angle, prepare, simulate


def test_equilibrium_at_2_rps():
    q_x = solve_equilibrium(PRESETS["nominal"]).q_x_deg
    assert q_x == pytest.approx((-18.11, -18.11), abs=0.05)


def test_equilibrium_at_3_rps():
    assert solve_equilibrium(PRESETS["water_3rps"]).q_x_deg == pytest.approx((-8.2, -8.2), abs=0.1)


def test_parallel_axis_inertia_option_changes_the_equilibrium():
    """docs/model.md (inertia_reference): the physically consistent inertia gives 21.8 deg instead of 18.1 deg."""
    config = PRESETS["nominal"].replace({"model.inertia_reference": "center_of_mass"})
    assert solve_equilibrium(config).q_x_deg[0] == pytest.approx(-21.8, abs=0.1)


def test_no_gravity_means_radially_outward():
    assert solve_equilibrium(PRESETS["space"]).q_x_deg == (0.0, 0.0)
    assert solve_equilibrium(PRESETS["nominal"].replace({"run.gravity_mps2": 0.0})).q_x_deg == (0.0, 0.0)


@pytest.mark.parametrize("preset", ["nominal", "space", "cm_above"])
@pytest.mark.parametrize("theta0", [0.1, 2.0])
def test_release_state_has_the_requested_nutation(preset, theta0):
    config = PRESETS[preset].replace({"run.initial_nutation_deg": theta0})
    equilibrium, model, _ = prepare(config)
    y0 = release_state(config, model, equilibrium)
    theta = nutation_angle(invariants(y0[None, :], model.packed)[2])[0]
    assert math.degrees(theta) == pytest.approx(theta0, rel=1e-10)


def test_basic_slosh_frequency():
    result = simulate(PRESETS["nominal"].replace({"run.duration_s": 300.0}))
    assert result.slosh_frequency_hz() == pytest.approx(0.75, abs=0.03)
