"""The thermal twin (issue 32; ``[plant.thermal]``, off by default): one lumped node for the oil
and the housing that holds it, heated by the circuit's loss lines of the energy balance, cooled
by convection to the ambient, and the oil's viscosity at its temperature feeding the laminar
leakage and the viscous damping back into the circuit.

The node, with C = V_oil rho_oil c_oil + m_housing c_housing and G = h A_housing::

    C dT/dt = P(t) - G (T - T_amb)

P is the heat of the loss lines (twin/physics/energy.py): the pumps' volumetric losses, the case
drains, the check and relief valves, the cylinder's leakage, the seal friction and the viscous
damping (all dissipated in the oil or at the cylinder's walls; the end stops' contact work and
the motor's friction are not; the motor's copper and iron losses heat its winding,
twin/physics/electrical.py). The runner hands the node each block of about 0.1 s
(twin/simulation/runner.py), with P the block's mean; over a block of length h, with
tau = C / G and T_inf = T_amb + P / G, the exact solution::

    T(h) = T_inf + (T_0 - T_inf) exp(-h / tau)
    Q_conv = G [(T_inf - T_amb) h + (T_0 - T_inf) tau (1 - exp(-h / tau))]    (convected)

so a constant P settles at T_amb + P/G with time constant C/G, and heat in = C (T_end - T_0)
+ Q_conv to round-off (tested). A block is far shorter than tau (minutes): the temperature is
piecewise constant over the blocks for the circuit, and the coefficients change between them.

Viscosity: the Walther relation of ASTM D341 through two datasheet points (kinematic viscosity
nu [mm^2/s] at 40 and 100 degC; default a typical ISO VG 46 mineral oil, 46 and 6.8 mm^2/s,
viscosity index about 100)::

    log10(log10(nu + 0.7)) = A - B log10(T / 1 K)

and the dynamic viscosity mu = rho nu with rho(T) = rho_15 (1 - alpha (T - 15 degC)). The
plant's leakage coefficients and damping hold at ``reference_temperature_C``; at T the laminar
ones (pump leakage, case drains, cylinder internal and external leakage) are divided and the
viscous damping multiplied by mu(T) / mu(T_ref). The valves' orifice flows do not depend on the
viscosity (turbulent). The bulk modulus stays constant: no source the project names gives beta(T)
for this oil (documented in docs/model.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from twin.core.config import Config, flag, num

#: Kelvin at 0 degC.
KELVIN = 273.15


@dataclass(frozen=True, kw_only=True)
class Thermal(Config):
    """The oil and housing's thermal data (module doc). Defaults: a compact closed DDH circuit
    of 2 L of ISO VG 46 in a 12 kg aluminium housing of 0.35 m^2 in still air."""

    where = "thermal"
    enabled: bool = flag(False, "the thermal node on (off: constant viscosity, today's runs)")
    oil_volume_m3: float = num(2.0e-3, "m^3", "oil in the circuit and its reservoir", 0.0)
    oil_density_kg_per_m3: float = num(870.0, "kg/m^3", "rho_15: the oil's density at 15 degC",
                                       0.0)
    oil_expansion_per_K: float = num(6.5e-4, "1/K", "alpha: the density's thermal expansion",
                                     0.0, 0.01, lo_open=False)
    oil_specific_heat_J_per_kg_K: float = num(1900.0, "J/(kg*K)", "c_oil", 0.0)
    housing_mass_kg: float = num(12.0, "kg", "the housing's mass at the oil's temperature",
                                 0.0, lo_open=False)
    housing_specific_heat_J_per_kg_K: float = num(900.0, "J/(kg*K)", "c of the housing "
                                                  "(aluminium)", 0.0)
    housing_area_m2: float = num(0.35, "m^2", "A: the housing's surface to the air", 0.0)
    heat_transfer_W_per_m2_K: float = num(10.0, "W/(m^2*K)", "h: natural convection and "
                                          "radiation to still air", 0.0)
    ambient_temperature_C: float = num(40.0, "degC", "the air around the housing", -273.15)
    start_temperature_C: float | None = num(None, "degC", "the oil at the start (default: the "
                                            "ambient)", -273.15, optional=True)
    reference_temperature_C: float = num(40.0, "degC", "where the plant's leakage and damping "
                                         "values hold", -273.15)
    viscosity_40C_mm2_per_s: float = num(46.0, "mm^2/s", "nu at 40 degC (ISO VG 46)", 0.0)
    viscosity_100C_mm2_per_s: float = num(6.8, "mm^2/s", "nu at 100 degC (ISO VG 46, VI 100)",
                                          0.0)

    def check_relations(self) -> None:
        from twin.core.errors import ConfigError
        if self.viscosity_100C_mm2_per_s >= self.viscosity_40C_mm2_per_s:
            raise ConfigError(f"thermal.viscosity_100C_mm2_per_s: got "
                              f"{self.viscosity_100C_mm2_per_s:g}; allowed: below "
                              f"viscosity_40C_mm2_per_s ({self.viscosity_40C_mm2_per_s:g}): oil "
                              "thins as it heats")

    @property
    def capacity_J_per_K(self) -> float:
        """C = V rho c_oil + m_housing c_housing."""
        return (self.oil_volume_m3 * self.oil_density_kg_per_m3
                * self.oil_specific_heat_J_per_kg_K
                + self.housing_mass_kg * self.housing_specific_heat_J_per_kg_K)

    @property
    def conductance_W_per_K(self) -> float:
        """G = h A."""
        return self.heat_transfer_W_per_m2_K * self.housing_area_m2

    @property
    def start_C(self) -> float:
        return (self.ambient_temperature_C if self.start_temperature_C is None
                else self.start_temperature_C)


def walther_mm2_per_s(t_C: float, nu40: float, nu100: float) -> float:
    """Kinematic viscosity [mm^2/s] at t_C by ASTM D341 through (40 degC, nu40) and
    (100 degC, nu100)."""
    w1, w2 = (math.log10(math.log10(nu + 0.7)) for nu in (nu40, nu100))
    l1, l2 = math.log10(40.0 + KELVIN), math.log10(100.0 + KELVIN)
    b = (w1 - w2) / (l2 - l1)
    a = w1 + b * l1
    return float(10.0 ** (10.0 ** (a - b * math.log10(t_C + KELVIN))) - 0.7)


def dynamic_viscosity_Pa_s(th: Thermal, t_C: float) -> float:
    """mu = rho(T) nu(T) [Pa*s]."""
    rho = th.oil_density_kg_per_m3 * (1.0 - th.oil_expansion_per_K * (t_C - 15.0))
    return rho * walther_mm2_per_s(t_C, th.viscosity_40C_mm2_per_s,
                                   th.viscosity_100C_mm2_per_s) * 1e-6


def viscosity_ratio(th: Thermal, t_C: float) -> float:
    """mu(T) / mu(T_ref): what the laminar leakage divides and the damping multiplies by."""
    return dynamic_viscosity_Pa_s(th, t_C) / dynamic_viscosity_Pa_s(th,
                                                                     th.reference_temperature_C)


def node_step(t0_C: float, power_W: float, h_s: float, capacity_J_per_K: float,
              conductance_W_per_K: float, ambient_C: float) -> tuple[float, float]:
    """The node's exact solution over h_s under the constant heat power_W (module doc): the
    temperature at its end and the heat convected to the ambient [J]."""
    tau = capacity_J_per_K / conductance_W_per_K
    t_inf = ambient_C + power_W / conductance_W_per_K
    g = -math.expm1(-h_s / tau)                 # 1 - exp(-h/tau), accurate for h << tau
    t1 = t_inf + (t0_C - t_inf) * (1.0 - g)
    convected = conductance_W_per_K * ((t_inf - ambient_C) * h_s + (t0_C - t_inf) * tau * g)
    return t1, convected


#: The loss lines (twin.physics.energy.ENERGY_CHANNELS) that heat the oil.
HEAT_LINES = ("energy_pump_a_J", "energy_pump_b_J", "energy_drains_J",
              "energy_check_valves_J", "energy_relief_valves_J", "energy_cylinder_leakage_J",
              "energy_seal_friction_J", "energy_damping_J")


#: The keys of :meth:`Node.ledger` (a run's metrics when the node is on).
LEDGER_KEYS = ("heat_in_J", "heat_stored_J", "heat_convected_J", "heat_closure_J",
               "oil_temperature_end_C", "oil_temperature_max_C", "viscosity_ratio_end")


class Node:
    """The thermal node of one plant: its temperature and ledger, and the plant's coefficients
    at that temperature (:meth:`exchange`, between the runner's blocks)."""

    def __init__(self, th: Thermal, circuit: Any, mechanics: Any) -> None:
        from twin.physics.energy import ENERGY_CHANNELS
        self.th = th
        self.capacity = th.capacity_J_per_K
        self.conductance = th.conductance_W_per_K
        self.base_circuit, self.base_mechanics = circuit, mechanics
        self.heat_slots = [ENERGY_CHANNELS.index(n) for n in HEAT_LINES]
        self.reset()

    def reset(self) -> None:
        self.temperature_C = self.th.start_C
        self.max_C = self.temperature_C
        self.heat_in_J = 0.0
        self.convected_J = 0.0
        self._heat_seen = 0.0

    def heat_so_far(self, energies: Any) -> float:
        """The heat lines' sum from the plant's cumulative energies."""
        return float(sum(float(energies[j]) for j in self.heat_slots))

    def exchange(self, energies: Any, h_s: float) -> tuple[Any, Any, float]:
        """A block of h_s seconds ended with the plant's cumulative energies ``energies``: its
        heat into the node, the node advanced, and the circuit and mechanics at the new
        temperature with the viscosity ratio (the laminar leakage divided, the damping
        multiplied by it)."""
        total = self.heat_so_far(energies)
        heat = total - self._heat_seen
        self._heat_seen = total
        if h_s > 0.0:
            self.temperature_C, conv = node_step(self.temperature_C, heat / h_s, h_s,
                                                 self.capacity, self.conductance,
                                                 self.th.ambient_temperature_C)
            self.heat_in_J += heat
            self.convected_J += conv
            self.max_C = max(self.max_C, self.temperature_C)
        return self.coefficients()

    def coefficients(self) -> tuple[Any, Any, float]:
        r = viscosity_ratio(self.th, self.temperature_C)
        c = self.base_circuit
        circuit = c._replace(c_pump_a=c.c_pump_a / r, c_pump_b=c.c_pump_b / r, c_i=c.c_i / r,
                             c_e=c.c_e / r, c_drain_a=c.c_drain_a / r,
                             c_drain_b=c.c_drain_b / r)
        mechanics = self.base_mechanics._replace(damping=self.base_mechanics.damping * r)
        return circuit, mechanics, r

    def ledger(self) -> dict[str, float]:
        """Heat in, stored (C (T - T_0)), convected and the closure [J]; the temperatures."""
        stored = self.capacity * (self.temperature_C - self.th.start_C)
        return {"heat_in_J": self.heat_in_J, "heat_stored_J": stored,
                "heat_convected_J": self.convected_J,
                "heat_closure_J": self.heat_in_J - stored - self.convected_J,
                "oil_temperature_end_C": self.temperature_C,
                "oil_temperature_max_C": self.max_C,
                "viscosity_ratio_end": viscosity_ratio(self.th, self.temperature_C)}
