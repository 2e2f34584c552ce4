"""Eq. (1) mass properties, Eq. (10) shape functions, Eq. (22) plate flow, Eq. (25) scaling."""

import math

import pytest
from scipy.integrate import quad

from rig_sim.liquid import (
    RPS_TO_RAD_S,
    liquid_body,
    paper_shape_min_fill_ratio,
    plate_flow_cstar,
    scale_cstar_to_spin,
    shape_functions,
)
from rig_sim.presets import GLYCERIN, HYDRAZINE, WATER

R = 0.0975


def test_half_full_tank_limits():
    body = liquid_body(R, R, 1000.0)
    assert body.mass_kg == pytest.approx(2.0 / 3.0 * math.pi * 1000.0 * R**3, rel=1e-12)
    assert body.inertia_a_kgm2 == pytest.approx(0.4 * body.mass_kg * R**2, rel=1e-12)
    assert body.inertia_b_kgm2 == pytest.approx(0.4 * body.mass_kg * R**2, rel=1e-12)
    assert body.com_offset_m == pytest.approx(3.0 * R / 8.0, rel=1e-12)


@pytest.mark.parametrize("fill", [0.2, 0.7, 1.3, 1.9])
def test_cap_against_slice_integration(fill):
    """Eq. (1) against integrating discs of the cap z in [-R, -R + H] (tank centre at z = 0)."""
    h, rho = fill * R, 1264.0
    body = liquid_body(R, h, rho)
    disc_area = lambda z: math.pi * (R**2 - z**2)  # noqa: E731
    lo, hi = -R, -R + h
    mass = rho * quad(disc_area, lo, hi)[0]
    first_moment = rho * quad(lambda z: z * disc_area(z), lo, hi)[0]
    axial = rho * quad(lambda z: 0.5 * math.pi * (R**2 - z**2) ** 2, lo, hi)[0]
    transverse = rho * quad(lambda z: 0.25 * math.pi * (R**2 - z**2) ** 2 + z**2 * disc_area(z), lo, hi)[0]
    assert body.mass_kg == pytest.approx(mass, rel=1e-10)
    assert body.com_offset_m == pytest.approx(-first_moment / mass, rel=1e-10)
    assert body.inertia_b_kgm2 == pytest.approx(axial, rel=1e-10)
    assert body.inertia_a_kgm2 == pytest.approx(transverse, rel=1e-10)


def test_center_of_mass_reference_is_parallel_axis_shift():
    body = liquid_body(R, 0.6 * R, 1000.0)
    i_t, i_ax = body.inertia_about_com("center_of_mass")
    assert i_t == pytest.approx(body.inertia_a_kgm2 - body.mass_kg * body.com_offset_m**2)
    assert i_ax == body.inertia_b_kgm2
    assert body.inertia_about_com("paper") == (body.inertia_a_kgm2, body.inertia_b_kgm2)


def test_shape_functions_at_half_fill():
    assert shape_functions(R, R, "paper") == pytest.approx((-1.0, -2.0))
    assert shape_functions(R, R, "integrated") == pytest.approx((-4.0 / 3.0, -4.0 / 3.0))


def test_integrated_shape_functions_vanish_for_an_empty_tank_and_printed_s_turns_positive():
    s, a = shape_functions(R, 1e-6 * R, "integrated")
    assert abs(s) < 1e-5 and abs(a) < 1e-5  # both vanish linearly in H/R
    threshold = paper_shape_min_fill_ratio()
    assert threshold == pytest.approx(0.318, abs=5e-4)
    assert shape_functions(R, (threshold - 1e-3) * R, "paper")[0] > 0.0
    assert shape_functions(R, (threshold + 1e-3) * R, "paper")[0] < 0.0


@pytest.mark.parametrize("liquid, expected", [(GLYCERIN, 7.24e-2), (WATER, 2.65e-3), (HYDRAZINE, 3.00e-3)])
def test_plate_flow_estimate_eq22(liquid, expected):
    cstar = plate_flow_cstar(R, R, liquid.kinematic_viscosity_m2s, 0.75 * RPS_TO_RAD_S, 2.0 * RPS_TO_RAD_S)
    assert cstar == pytest.approx(expected, rel=0.01)


def test_spin_scaling_eq25():
    assert scale_cstar_to_spin(2.0e-3, 2.0, 3.0) == pytest.approx(1.63e-3, rel=0.01)
    assert scale_cstar_to_spin(1.0, 2.0, 8.0) == pytest.approx(0.5)
