"""Liquid friction models: the C* that each tank's liquid gets (docs/model.md, "Friction models").

``friction.model = "paper"`` (the default) uses the configured C*_a and C*_s unchanged, Eqs. (9)-(12).
``"boundary_internal"`` computes one C* for both modes from the liquid, the tank and the spin,
as the sum of a boundary-layer (Stokes layer) part and an internal (volume) part:

    C*_eff = c_b * (pi rho R^3 / m) * E^(1/2)  +  c_i * (rho R^3 / m) * (R omega_sp^2 / a_c)^(1/2)

with E = nu / (omega_sp R^2) the Ekman number, a_c = r_0 omega_sp^2 the centrifugal acceleration at
the tank centre (r_0 its distance from the spin axis), m the liquid mass (Eq. 1a), and the two
dimensionless gains c_b (``friction.boundary_gain``) and c_i (``friction.internal_gain``). C*_eff then
enters Eq. (12) as C*_a = C*_s, with the configured exponents and shape functions; its torque is the
force times the tank radius R whatever ``model.friction_torque`` says (:func:`physical_lever_factor`).

- Boundary layer: over an oscillating wall the shear stress is rho (omega nu)^(1/2) times the
  relative velocity (Eq. 20b); with omega_p = c_b^2 omega_sp this term *is* the plate-flow
  estimate of Eq. (22). It carries the viscosity and falls with the tank size as E^(1/2).
- Internal motion: dissipation in the liquid's volume, by the inertial waves and internal shear
  that the nutation drives, taken independent of the viscosity. Its force scales with the
  volume's inertia rho R^3 and with (R omega_sp^2 / a_c)^(1/2) = omega_sp / omega_c, the ratio of the
  spin to the centrifugal slosh frequency omega_c = (a_c / R)^(1/2) of a tank at r_0: a tank
  nearer the spin axis (weaker restoring acceleration) or a larger one moves more inside.

``"boundary_shear"`` gives the internal part a weak viscosity dependence and the ground's gravity:
its term is multiplied by E^beta (beta = ``friction.internal_ekman_exponent``: internal shear layers
whose thickness falls with the Ekman number) and by 1/cos(alpha_g) = (1 + (g/a_c)^2)^(1/2), the tilt of
the effective gravity at the tank from the radial direction (1 in space): three parameters.

With ``internal_gain = 0`` and ``model.friction_torque = as_printed`` the family is the paper's model with
C* = Eq. (22) at omega_p = c_b^2 omega_sp; under every convention :func:`boundary_gain_for_cstar` gives the
c_b with which it reproduces the paper's model with a given C* exactly.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from rig_sim.liquid import RPS_TO_RAD_S, liquid_body

if TYPE_CHECKING:
    from rig_sim.config import RigConfig, Tank

FRICTION_MODELS = ("paper", "boundary_internal", "boundary_shear")
"""Values of ``friction.model``."""


def tank_offset_m(config: RigConfig, tank: Tank) -> float:
    """r_0: the tank centre's horizontal distance from the spin axis through the bearing [m]
    (with the main body's c.m. offset when ``model.tank_reference = main_body_cm``)."""
    offset = config.main_body.com_m if config.model.tank_reference == "main_body_cm" else (0.0, 0.0, 0.0)
    return math.hypot(tank.center_m[0] + offset[0], tank.center_m[1] + offset[1])


def boundary_term(config: RigConfig, tank: Tank) -> float:
    """C* per unit c_b: (pi rho R^3 / m) E^(1/2), dimensionless."""
    r, rho = tank.radius_m, config.liquid.density_kgm3
    mass = liquid_body(r, tank.fill_height_m, rho).mass_kg
    spin = config.run.spin_rps * RPS_TO_RAD_S
    ekman = config.liquid.kinematic_viscosity_m2s / (spin * r * r)
    return math.pi * rho * r**3 / mass * math.sqrt(ekman)


def internal_term(config: RigConfig, tank: Tank) -> float:
    """C* per unit c_i: (rho R^3 / m) (R omega_sp^2 / a_c)^(1/2) = (rho R^3 / m) (R / r_0)^(1/2)."""
    r, rho = tank.radius_m, config.liquid.density_kgm3
    mass = liquid_body(r, tank.fill_height_m, rho).mass_kg
    return rho * r**3 / mass * math.sqrt(r / tank_offset_m(config, tank))


def ekman_number(config: RigConfig, tank: Tank) -> float:
    """E = nu / (omega_sp R^2), dimensionless."""
    spin = config.run.spin_rps * RPS_TO_RAD_S
    return config.liquid.kinematic_viscosity_m2s / (spin * tank.radius_m**2)


def gravity_tilt_factor(config: RigConfig, tank: Tank) -> float:
    """1 / cos(alpha_g) = (1 + (g / a_c)^2)^(1/2): the effective gravity's tilt from the radial
    direction at the tank (1 in space)."""
    if config.is_space:
        return 1.0
    spin = config.run.spin_rps * RPS_TO_RAD_S
    return math.hypot(1.0, config.run.gravity_mps2 / (tank_offset_m(config, tank) * spin**2))


def effective_cstar(config: RigConfig, tank: Tank) -> tuple[float, float]:
    """(C*_a, C*_s) that the liquid of ``tank`` gets under ``friction.model``, dimensionless."""
    fric = config.friction
    if fric.model == "paper":
        return fric.cstar_a, fric.cstar_s
    if fric.model in ("boundary_internal", "boundary_shear"):
        cstar = float(family_cstar(fric.model, config, tank, fric.boundary_gain, fric.internal_gain,
                                   fric.internal_ekman_exponent))
        return cstar, cstar
    raise ValueError(f"unknown friction model {fric.model!r}")


def family_cstar(model: str, config: RigConfig, tank: Tank, boundary_gain: Any, internal_gain: Any,
                 internal_ekman_exponent: Any = 0.0) -> Any:
    """C* (both modes) of the family ``model`` (boundary_internal, boundary_shear) for ``tank``; the
    parameters may be numpy arrays (posterior samples), the result then is one."""
    internal = internal_term(config, tank)
    if model == "boundary_shear":
        internal = internal * ekman_number(config, tank) ** internal_ekman_exponent * gravity_tilt_factor(config, tank)
    elif model != "boundary_internal":
        raise ValueError(f"{model!r} is not a friction model family")
    return physical_lever_factor(config, tank) * (boundary_gain * boundary_term(config, tank)
                                                   + internal_gain * internal)


def physical_lever_factor(config: RigConfig, tank: Tank) -> float:
    """R / lever of ``model.friction_torque``: the family's torque is a force times the tank radius R
    (Eq. 9b as printed, the dimensionally consistent lever) whatever the convention, so its C* is
    scaled by R / (1 m) under ``paper_results`` and by 1 under ``as_printed``."""
    from rig_sim.friction import lever_arm_m  # rig_sim.friction imports this module

    return tank.radius_m / lever_arm_m(config.model.friction_torque, tank.radius_m)


def boundary_gain_for_cstar(config: RigConfig, tank: Tank, cstar: float) -> float:
    """The c_b with which ``boundary_internal`` (c_i = 0) gives the C* ``cstar`` for ``tank``."""
    return cstar / (boundary_term(config, tank) * physical_lever_factor(config, tank))
