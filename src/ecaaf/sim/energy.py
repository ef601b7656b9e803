"""Rotary-wing propulsion power and mission energy.

Level-flight model of Zeng, Xu, Zhang, "Energy minimization for wireless communication with
rotary-wing UAV", IEEE TWC 18(4), 2019, eq. (12) and Table I:

    P(V) = P0 (1 + 3 V^2 / U_tip^2) + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
           + 1/2 d0 rho s A V^3

with blade profile power P0 = (delta/8) rho s A Omega^3 R^3, induced hover power
Pi = (1 + k) W^1.5 / sqrt(2 rho A), tip speed U_tip = Omega R and mean induced hover velocity
v0 = sqrt(W / (2 rho A)). Check values: P(0/5/10/15/20 m/s) = 168.5/143.6/126.0/138.5/178.3 W.

Vertical motion (an extension — the paper's model is level flight only): the power at a step
is P(V_h) of the horizontal speed plus the rate of potential-energy gain W * max(v_z, 0) while
climbing; descent is not credited (no regeneration), so energy is never underestimated by it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ecaaf.sim.trace import Trace


@dataclass(frozen=True)
class RotaryWingParams:
    """Table I of Zeng, Xu, Zhang (2019)."""

    weight_n: float = 20.0  # W, aircraft weight
    air_density_kg_per_m3: float = 1.225  # rho
    rotor_radius_m: float = 0.4  # R
    rotor_disc_area_m2: float = 0.503  # A
    blade_angular_velocity_rad_per_s: float = 300.0  # Omega
    rotor_solidity: float = 0.05  # s
    profile_drag_coefficient: float = 0.012  # delta
    induced_power_correction: float = 0.1  # k
    fuselage_drag_ratio: float = 0.6  # d0

    @property
    def blade_profile_power_w(self) -> float:
        """P0 = (delta/8) rho s A Omega^3 R^3 (79.86 W)."""
        return (
            self.profile_drag_coefficient
            / 8.0
            * self.air_density_kg_per_m3
            * self.rotor_solidity
            * self.rotor_disc_area_m2
            * self.blade_angular_velocity_rad_per_s**3
            * self.rotor_radius_m**3
        )

    @property
    def induced_power_w(self) -> float:
        """Pi = (1 + k) W^1.5 / sqrt(2 rho A) (88.63 W)."""
        return (
            (1.0 + self.induced_power_correction)
            * self.weight_n**1.5
            / math.sqrt(2.0 * self.air_density_kg_per_m3 * self.rotor_disc_area_m2)
        )

    @property
    def tip_speed_mps(self) -> float:
        """U_tip = Omega R (120 m/s)."""
        return self.blade_angular_velocity_rad_per_s * self.rotor_radius_m

    @property
    def induced_velocity_mps(self) -> float:
        """v0 = sqrt(W / (2 rho A)) (4.03 m/s)."""
        return math.sqrt(self.weight_n / (2.0 * self.air_density_kg_per_m3 * self.rotor_disc_area_m2))


DEFAULT_ROTARY_WING = RotaryWingParams()


def propulsion_power_w(
    speed_mps: ArrayLike, params: RotaryWingParams = DEFAULT_ROTARY_WING
) -> NDArray[np.float64]:
    """Level-flight propulsion power P(V), W, vectorised over the horizontal speed V (m/s)."""
    v = np.abs(np.asarray(speed_mps, dtype=np.float64))
    p0, pi = params.blade_profile_power_w, params.induced_power_w
    u, v0 = params.tip_speed_mps, params.induced_velocity_mps
    blade = p0 * (1.0 + 3.0 * v**2 / u**2)
    induced = pi * np.sqrt(np.sqrt(1.0 + v**4 / (4.0 * v0**4)) - v**2 / (2.0 * v0**2))
    parasite = 0.5 * params.fuselage_drag_ratio * params.air_density_kg_per_m3
    parasite *= params.rotor_solidity * params.rotor_disc_area_m2
    return np.asarray(blade + induced + parasite * v**3, dtype=np.float64)


def flight_power_w(
    velocity_mps: ArrayLike, params: RotaryWingParams = DEFAULT_ROTARY_WING
) -> NDArray[np.float64]:
    """Power at 3D velocities (..., 3): P(|v_xy|) + W * max(v_z, 0) (see the module doc)."""
    vel = np.asarray(velocity_mps, dtype=np.float64)
    v_h = np.hypot(vel[..., 0], vel[..., 1])
    return propulsion_power_w(v_h, params) + params.weight_n * np.maximum(vel[..., 2], 0.0)


def mission_energy_j(trace: Trace, params: RotaryWingParams = DEFAULT_ROTARY_WING) -> float:
    """Propulsion energy of a trace, J: sum of P(row k) * (t_{k+1} - t_k) (zero-order hold)."""
    if len(trace) < 2:
        return 0.0
    dt = np.diff(trace["t_s"])
    power = flight_power_w(trace.velocities_mps[:-1], params)
    return float(np.sum(power * dt))


def min_power_speed_mps(params: RotaryWingParams = DEFAULT_ROTARY_WING) -> float:
    """Speed minimising P(V) (maximum endurance), m/s: about 10.2 m/s for Table I."""
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(
        lambda v: float(propulsion_power_w(v, params)),
        bounds=(0.0, params.tip_speed_mps / 2),
        method="bounded",
        options={"xatol": 1e-6},
    )
    return float(res.x)
