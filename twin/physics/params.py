"""Plant parameters: frozen dataclasses in SI units, the paper's values as defaults.

Every section is a :class:`twin.core.config.Config` like every other config of the project (one
validation system): each field declared with ``num`` or ``choice`` carries its unit, a one-line
doc and its allowed range, validated on construction, so a bad value is a :class:`ConfigError`
naming ``<section>.<field>`` and the range. Variants are made with :func:`dataclasses.replace`.

Pressures are absolute [Pa] everywhere. Pump displacements are per revolution [m^3/rev] and motor
speeds are in revolutions per second [rev/s] (``n`` in the paper); the only non-SI values (rpm)
carry the unit in their name and are converted by properties.

Sources: paper Table 1 and section 2.2 via ``DESIGN.md``; every value the paper does not give is a
stated assumption (see ``model/README.md`` and the project README).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from twin.core.config import Config, choice, num
from twin.core.errors import ConfigError
from twin.physics.electrical import Electrical
from twin.physics.servo_valve import ServoValve
from twin.physics.thermal import Thermal

#: The fidelities of the hydraulic circuit (see twin/physics/hydraulics.py).
FIDELITIES = ("paper", "full")


@dataclass(frozen=True, kw_only=True)
class Cylinder(Config):
    """Differential cylinder, moving mass and cylinder leakage (paper Table 1, eqs. 1-7)."""

    where = "cylinder"
    bore_m: float = num(0.060, "m", "piston diameter", 0.0)
    rod_m: float = num(0.030, "m", "rod diameter", 0.0)
    stroke_m: float = num(0.400, "m", "stroke; x in [0, stroke], 0 fully retracted", 0.0)
    dead_volume_a_m3: float = num(55.8e-6, "m^3", "chamber A volume at x = 0 (V_0A)", 0.0)
    dead_volume_b_m3: float = num(18.2e-6, "m^3", "chamber B volume at x = stroke (V_0B)", 0.0)
    mass_kg: float = num(100.0, "kg", "moving mass: piston, rod and load (M)", 0.0)
    damping_N_s_per_m: float = num(100.0, "N*s/m", "viscous damping of the piston (B)", 0.0,
                                  lo_open=False)
    spring_N_per_m: float = num(0.0, "N/m", "load spring stiffness (k; paper: 0)", 0.0,
                               lo_open=False)
    internal_leakage_m3_per_s_Pa: float = num(
        0.0, "m^3/(s*Pa)", "leakage A->B across the piston (c_i; paper: none)", 0.0, lo_open=False)
    external_leakage_m3_per_s_Pa: float = num(
        0.0, "m^3/(s*Pa)", "leakage out of each chamber to the outside (c_e)", 0.0, lo_open=False)
    coulomb_friction_N: float = num(0.0, "N", "seal friction while sliding (F_c; MuJoCo "
                                   "frictionloss)", 0.0, lo_open=False)
    breakaway_friction_N: float = num(0.0, "N", "seal friction at rest (F_s >= F_c; 0: equal to "
                                     "F_c, no Stribeck effect)", 0.0, lo_open=False)
    stribeck_velocity_m_per_s: float = num(0.01, "m/s", "Stribeck velocity v_s: friction "
                                          "F_c + (F_s - F_c) exp(-(v/v_s)^2)", 0.0)

    def check_relations(self) -> None:
        if self.rod_m >= self.bore_m:
            raise ConfigError(
                f"cylinder.rod_m: got {self.rod_m:g} m with bore {self.bore_m:g} m; "
                "allowed: rod_m < bore_m")
        if 0.0 < self.breakaway_friction_N < self.coulomb_friction_N:
            raise ConfigError(
                f"cylinder.breakaway_friction_N: got {self.breakaway_friction_N:g} N below "
                f"coulomb_friction_N {self.coulomb_friction_N:g} N; allowed: 0 or >= it")

    def friction_N(self, v: float) -> float:
        """Magnitude of the seal friction at speed v [m/s] (viscous part: damping_N_s_per_m):
        F_c + (F_s - F_c) exp(-(v/v_s)^2), F_s = max(breakaway, coulomb)."""
        f_s = max(self.breakaway_friction_N, self.coulomb_friction_N)
        r = v / self.stribeck_velocity_m_per_s
        return self.coulomb_friction_N + (f_s - self.coulomb_friction_N) * math.exp(-r * r)

    @property
    def area_a_m2(self) -> float:
        """Piston-side area A_A."""
        return math.pi / 4.0 * self.bore_m**2

    @property
    def area_b_m2(self) -> float:
        """Rod-side (annulus) area A_B."""
        return math.pi / 4.0 * (self.bore_m**2 - self.rod_m**2)

    def volume_a_m3(self, x: float) -> float:
        """V_A = V_0A + A_A x (paper eq. 3)."""
        return self.dead_volume_a_m3 + self.area_a_m2 * x

    def volume_b_m3(self, x: float) -> float:
        """V_B = V_0B + A_B (L - x) (paper eq. 4, corrected: DESIGN.md)."""
        return self.dead_volume_b_m3 + self.area_b_m2 * (self.stroke_m - x)


@dataclass(frozen=True, kw_only=True)
class Fluid(Config):
    """The oil. ``linear``: a constant effective bulk modulus (the paper's beta_e), pressures may
    go anywhere. ``entrained-air``: the liquid (bulk modulus ``bulk_modulus_Pa``) carries a volume
    fraction ``air_fraction`` of undissolved air at ``air_reference_pressure_Pa``, compressed
    polytropically, so the effective bulk modulus falls at low pressure (twin/physics/hydraulics.py,
    ``bulk_modulus``), and below ``vapour_pressure_Pa`` the oil cavitates at that pressure; each
    chamber then carries its oil mass as its state, so mass is conserved by construction."""

    where = "fluid"
    bulk_modulus_Pa: float = num(1.4e9, "Pa", "effective bulk modulus (beta_e); entrained-air: "
                                "the pure liquid's", 0.0)
    model: str = choice("linear", ("linear", "entrained-air"),
                         "linear: constant bulk modulus (the paper); entrained-air: "
                         "pressure-dependent bulk modulus with air and a vapour pressure")
    air_fraction: float = num(0.005, "-", "entrained-air: air volume fraction at the reference "
                             "pressure", 0.0, 1.0, lo_open=False, hi_open=True)
    air_reference_pressure_Pa: float = num(1.01325e5, "Pa", "entrained-air: pressure at which "
                                          "air_fraction holds, absolute", 0.0)
    air_polytropic_index: float = num(1.0, "-", "entrained-air: 1 isothermal, 1.4 adiabatic",
                                     1.0, 1.67, lo_open=False, hi_open=False)
    vapour_pressure_Pa: float = num(2000.0, "Pa", "entrained-air: the oil cavitates at this "
                                   "absolute pressure", 0.0)


@dataclass(frozen=True, kw_only=True)
class Pumps(Config):
    """The two fixed pumps on one shaft (paper Table 1, eqs. 5-6).

    ``paper`` fidelity delivers q = n D eta (eqs. 5-6). ``full`` fidelity delivers the geometric
    flow n D less a laminar leakage c (p_high - p_low), with c chosen so that at the rated speed and
    the rated pressure difference the delivered flow is eta * n D: the same eta, read as a
    volumetric efficiency at a stated operating point.
    """

    where = "pumps"
    displacement_a_m3_per_rev: float = num(13.03e-6, "m^3/rev", "A-side pump (D_A)", 0.0)
    displacement_b_m3_per_rev: float = num(9.35e-6, "m^3/rev", "B-side pump (D_B)", 0.0)
    efficiency_a: float = num(0.85, "-", "pump A efficiency (eta_A)", 0.0, 1.0,
                               hi_open=False)
    efficiency_b: float = num(0.85, "-", "pump B efficiency (eta_B)", 0.0, 1.0,
                               hi_open=False)
    rated_pressure_difference_Pa: float = num(
        100e5, "Pa", "full fidelity: pressure difference at which the efficiency holds", 0.0)
    leakage_from: str = choice(
        "efficiency", ("efficiency", "coefficient"),
        "efficiency: full fidelity derives each pump's laminar leakage from its efficiency at the "
        "rated point (paper fidelity: q = n D eta, no leakage); coefficient: the two coefficients "
        "below, in both fidelities, with q = n D less the leakage")
    leakage_coefficient_a_m3_per_s_Pa: float = num(
        0.0, "m^3/(s*Pa)", "pump A internal leakage (leakage_from = coefficient)", 0.0,
        lo_open=False)
    leakage_coefficient_b_m3_per_s_Pa: float = num(
        0.0, "m^3/(s*Pa)", "pump B internal leakage (leakage_from = coefficient)", 0.0,
        lo_open=False)
    case_drain_a_m3_per_s_Pa: float = num(
        0.0, "m^3/(s*Pa)", "pump A external leakage from its chamber port to the case at "
        "circuit.tank_pressure_Pa, lost from the circuit (both fidelities)", 0.0, lo_open=False)
    case_drain_b_m3_per_s_Pa: float = num(
        0.0, "m^3/(s*Pa)", "pump B external leakage, as pump A's", 0.0, lo_open=False)

    def leakage_a_m3_per_s_Pa(self, rated_speed_rev_per_s: float) -> float:
        return ((1.0 - self.efficiency_a) * self.displacement_a_m3_per_rev
                * rated_speed_rev_per_s / self.rated_pressure_difference_Pa)

    def leakage_b_m3_per_s_Pa(self, rated_speed_rev_per_s: float) -> float:
        return ((1.0 - self.efficiency_b) * self.displacement_b_m3_per_rev
                * rated_speed_rev_per_s / self.rated_pressure_difference_Pa)


@dataclass(frozen=True, kw_only=True)
class Accumulator(Config):
    """Gas-charged accumulator, the low-pressure reservoir (paper Table 1: 0.7 L).

    Polytropic gas p V^kappa = const. ``paper`` fidelity holds it at ``initial_pressure_Pa``.
    """

    where = "accumulator"
    volume_m3: float = num(0.7e-3, "m^3", "gas volume at precharge (0.7 L)", 0.0)
    precharge_Pa: float = num(5e5, "Pa", "gas precharge pressure, absolute (assumed)", 0.0)
    initial_pressure_Pa: float = num(10e5, "Pa", "pressure at the start, absolute (assumed)", 0.0)
    polytropic_index: float = num(1.4, "-", "kappa: 1 isothermal, 1.4 adiabatic", 1.0, 1.67,
                                 lo_open=False)

    def check_relations(self) -> None:
        if self.initial_pressure_Pa < self.precharge_Pa:
            raise ConfigError(
                f"accumulator.initial_pressure_Pa: got {self.initial_pressure_Pa:g} Pa below the "
                f"precharge {self.precharge_Pa:g} Pa; allowed: >= precharge_Pa")

    @property
    def initial_gas_volume_m3(self) -> float:
        return float(self.volume_m3 * (self.precharge_Pa / self.initial_pressure_Pa) ** (
            1.0 / self.polytropic_index))


@dataclass(frozen=True, kw_only=True)
class Valves(Config):
    """Anti-cavitation check valve and relief valve per chamber (paper Figure 1; values assumed).

    Both are laminar (linear) orifices beyond their cracking pressure, with a quadratic blend of
    width ``*_transition_Pa`` so the flow is continuously differentiable (see hydraulics.ramp).
    """

    where = "valves"
    check_cracking_Pa: float = num(0.3e5, "Pa", "check valve opens at p_acc - p > this", 0.0,
                                  lo_open=False)
    check_conductance_m3_per_s_Pa: float = num(
        5e-9, "m^3/(s*Pa)", "check valve: 30 L/min at 1 bar past cracking", 0.0)
    check_transition_Pa: float = num(0.05e5, "Pa", "check valve opening blend", 0.0)
    relief_cracking_Pa: float = num(200e5, "Pa", "relief valve opens at p - p_acc > this", 0.0)
    relief_conductance_m3_per_s_Pa: float = num(
        5e-10, "m^3/(s*Pa)", "relief valve: 30 L/min at 10 bar override", 0.0)
    relief_transition_Pa: float = num(1e5, "Pa", "relief valve opening blend", 0.0)


@dataclass(frozen=True, kw_only=True)
class Motor(Config):
    """Servo motor and its drive (paper Table 1: 4.5 N*m, 2500 rpm; the rest assumed).

    ``full`` fidelity: a shaft of inertia J whose speed follows the command through a PI speed
    loop of the stated bandwidth, its torque saturating at ``torque_limit_Nm``. ``paper``
    fidelity: the motor is ideal (n = command), as the paper neglects its dynamics.
    """

    where = "motor"
    rated_torque_Nm: float = num(4.5, "N*m", "rated torque", 0.0)
    rated_speed_rpm: float = num(2500.0, "rpm", "rated speed", 0.0)
    torque_limit_Nm: float = num(13.5, "N*m", "drive torque limit (3x rated, a usual peak)", 0.0)
    speed_limit_rpm: float = num(3000.0, "rpm", "speed command limit (full fidelity)", 0.0)
    inertia_kg_m2: float = num(1.2e-3, "kg*m^2", "rotor plus both pumps", 0.0)
    speed_loop_bandwidth_Hz: float = num(200.0, "Hz", "PI speed loop bandwidth", 0.0)
    friction_Nm_s_per_rad: float = num(0.0, "N*m*s/rad", "viscous shaft friction", 0.0,
                                      lo_open=False)
    drive: str = choice(
        "auto", ("auto", "unlimited", "ideal", "pi"),
        "unlimited: the paper's n = command, no limits; ideal: the speed follows the command "
        "within speed_limit_rpm and slew_limit_rpm_per_s; pi: the PI speed loop with its "
        "torque limit; auto: as the fidelity preset says (paper: unlimited, full: pi)")
    slew_limit_rpm_per_s: float = num(0.0, "rpm/s", "ideal drive: largest speed change per second "
                                     "(0: none)", 0.0, lo_open=False)

    @property
    def rated_speed_rev_per_s(self) -> float:
        return self.rated_speed_rpm / 60.0

    @property
    def speed_limit_rev_per_s(self) -> float:
        return self.speed_limit_rpm / 60.0


@dataclass(frozen=True, kw_only=True)
class CircuitTopology(Config):
    """Where the pumps draw from and return to: the accumulator of the paper's closed circuit,
    or a tank at a stated pressure (open circuit; check valves and relief valves to the tank)."""

    where = "circuit"
    topology: str = choice("closed", ("closed", "open", "valve"),
                            "closed: the gas accumulator of the paper's Figure 1 (full fidelity; "
                            "paper fidelity holds it at its initial pressure); open: a tank at "
                            "tank_pressure_Pa, in both fidelities; valve: the valve-controlled "
                            "drive DDH replaces (a constant-pressure [plant.supply] and a 4/3 "
                            "[plant.servo_valve], return to the tank; twin/physics/valve_drive.py)")
    tank_pressure_Pa: float = num(1e5, "Pa", "open circuit: tank pressure, absolute; both "
                                 "circuits: the pumps' case (case drain) pressure", 0.0)
    pump_flow: str = choice("auto", ("auto", "scaled", "leaking"),
                            "scaled: q = n D eta (the paper's eqs. 5-6; with leakage "
                            "coefficients, geometric less c dp); leaking: geometric less the "
                            "laminar leakage of eta at the rated point (or the coefficients); "
                            "auto: as the fidelity preset says")
    valves: str = choice("auto", ("auto", "off", "on"), "the check and relief valves: off (the "
                         "paper) | on; auto: as the fidelity preset says")
    accumulator: str = choice("auto", ("auto", "fixed", "gas"), "fixed: at its initial "
                              "pressure (the paper) | gas: polytropic; auto: as the fidelity "
                              "preset says")


@dataclass(frozen=True, kw_only=True)
class Supply(Config):
    """The valve drive's pressure supply (``circuit.topology = "valve"``,
    twin/physics/valve_drive.py): one pump on the motor of [plant.motor] at a constant speed,
    into a supply line (oil, and a gas accumulator when ``accumulator_volume_m3`` > 0)."""

    where = "supply"
    pump: str = choice("fixed", ("fixed", "compensated", "load-sensing"),
                       "fixed: a fixed pump, the relief valve at pressure_Pa spills what the "
                       "valve does not take; compensated: a pressure-compensated pump holds "
                       "pressure_Pa; load-sensing: it holds the highest chamber pressure + "
                       "margin_Pa (at most pressure_Pa)")
    pressure_Pa: float = num(100e5, "Pa", "relief setting (fixed) or compensator setting / "
                             "maximum (compensated, load-sensing), above the tank", 0.0)
    displacement_m3_per_rev: float = num(16e-6, "m^3/rev", "the supply pump's (full) "
                                         "displacement", 0.0)
    speed_rpm: float = num(1500.0, "rpm", "the supply motor's constant speed command", 0.0)
    leakage_m3_per_s_Pa: float = num(2e-12, "m^3/(s*Pa)", "the pump's laminar leakage (2e-12: "
                                     "95 % volumetric at 1500 rpm and 100 bar)", 0.0,
                                     lo_open=False)
    compensator_band_Pa: float = num(5e5, "Pa", "compensated, load-sensing: the displacement "
                                     "falls from full to zero over this band below the setting",
                                     0.0)
    margin_Pa: float = num(15e5, "Pa", "load-sensing: the supply above the highest chamber "
                           "pressure", 0.0)
    relief_above_Pa: float = num(20e5, "Pa", "compensated, load-sensing: the safety relief "
                                 "valve cracks this far above pressure_Pa", 0.0, lo_open=False)
    relief_conductance_m3_per_s_Pa: float = num(5e-9, "m^3/(s*Pa)", "the supply relief valve "
                                                "past cracking (30 L/min at 1 bar)", 0.0)
    line_volume_m3: float = num(0.5e-3, "m^3", "oil in the supply line", 0.0)
    accumulator_volume_m3: float = num(0.0, "m^3", "a gas accumulator on the supply line "
                                       "(0: none)", 0.0, lo_open=False)
    accumulator_precharge_Pa: float = num(60e5, "Pa", "its gas precharge, absolute", 0.0)

    @property
    def speed_rev_per_s(self) -> float:
        return self.speed_rpm / 60.0


@dataclass(frozen=True, kw_only=True)
class Mechanism(Config):
    """What the cylinder drives: the paper's slide with its moving mass (model/ddh.xml), or the
    boom of a small crane arm under gravity (model/boom.xml, twin/physics/boom.py), whose load and
    effective mass change with the angle and which can pick up a payload mid-run."""

    where = "mechanism"
    model: str = choice("cylinder", ("cylinder", "boom"),
                         "cylinder: model/ddh.xml, the moving mass cylinder.mass_kg on a slide; "
                         "boom: model/boom.xml (its masses are the MJCF's; cylinder.mass_kg "
                         "stays the controllers' nominal mass)")
    payload_kg: float = num(100.0, "kg", "boom: the payload's mass", 0.0)
    attach_s: float = num(0.0, "s", "boom: the payload hangs on the boom from this time (0: "
                         "from the start); before it waits on its stand", 0.0, lo_open=False)
    release_s: float = num(0.0, "s", "boom: the payload is set on the stand where it is at this "
                          "time (0: never)", 0.0, lo_open=False)
    pick_angle_deg: float = num(0.0, "deg", "boom: the boom angle at which the payload waits "
                                "on its stand (attach_s > 0)", -90.0, 90.0, lo_open=False,
                                hi_open=False)

    def check_relations(self) -> None:
        if self.release_s and self.release_s <= self.attach_s:
            raise ConfigError(f"mechanism.release_s: got {self.release_s:g} s, not after "
                              f"attach_s {self.attach_s:g} s; allowed: 0 (never) or later")


@dataclass(frozen=True, kw_only=True)
class PlantParams:
    """Everything about the machine. ``dataclasses.replace`` makes variants."""

    cylinder: Cylinder = field(default_factory=Cylinder)
    fluid: Fluid = field(default_factory=Fluid)
    pumps: Pumps = field(default_factory=Pumps)
    accumulator: Accumulator = field(default_factory=Accumulator)
    valves: Valves = field(default_factory=Valves)
    motor: Motor = field(default_factory=Motor)
    circuit: CircuitTopology = field(default_factory=CircuitTopology)
    mechanism: Mechanism = field(default_factory=Mechanism)
    electrical: Electrical = field(default_factory=Electrical)
    thermal: Thermal = field(default_factory=Thermal)
    supply: Supply = field(default_factory=Supply)
    servo_valve: ServoValve = field(default_factory=ServoValve)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, f.default_factory):  # type: ignore[arg-type]
                raise ConfigError(f"plant.{f.name}: got {type(v).__name__}; allowed: "
                                  f"{f.default_factory.__name__}")  # type: ignore[union-attr]

    def hydraulic_frequency_Hz(self, x: float) -> float:
        """sqrt(beta_e/M (A_A^2/V_A + A_B^2/V_B)) / 2 pi: the undamped hydraulic mode at x."""
        c = self.cylinder
        k = self.fluid.bulk_modulus_Pa * (c.area_a_m2**2 / c.volume_a_m3(x)
                                          + c.area_b_m2**2 / c.volume_b_m3(x))
        return math.sqrt(k / c.mass_kg) / (2.0 * math.pi)


#: What each fidelity preset sets where a plant field says "auto" (the one place a fidelity is
#: decided: :func:`with_fidelity`, applied when a scenario is read).
FIDELITY_PRESETS: dict[str, dict[tuple[str, str], str]] = {
    "paper": {("circuit", "pump_flow"): "scaled", ("circuit", "valves"): "off",
              ("circuit", "accumulator"): "fixed", ("motor", "drive"): "unlimited"},
    "full": {("circuit", "pump_flow"): "leaking", ("circuit", "valves"): "on",
             ("circuit", "accumulator"): "gas", ("motor", "drive"): "pi"},
}


def with_fidelity(params: PlantParams, fidelity: str) -> PlantParams:
    """``params`` with every field that says "auto" set as the fidelity preset says; fields
    given explicitly stay (paper fidelity with the valves on: ``circuit.valves = "on"``)."""
    preset = FIDELITY_PRESETS[check_fidelity(fidelity)]
    changes: dict[str, dict[str, str]] = {}         # section -> its "auto" fields' values
    for (sec, name), value in preset.items():
        if getattr(getattr(params, sec), name) == "auto":
            changes.setdefault(sec, {})[name] = value
    if not changes:
        return params
    return replace(params, **{sec: replace(getattr(params, sec), **fields)
                              for sec, fields in changes.items()})


def preset_of(params: PlantParams) -> str:
    """The fidelity preset a resolved plant's fields are (a label): paper, full or custom."""
    for name, preset in FIDELITY_PRESETS.items():
        if all(getattr(getattr(params, s), f) == v for (s, f), v in preset.items()):
            return name
    return "custom"


def resolved(params: PlantParams) -> bool:
    """No field left at "auto": what the plant is built from (:func:`with_fidelity`)."""
    return all(getattr(getattr(params, sec), name) != "auto"
               for sec, name in FIDELITY_PRESETS["paper"])


def check_fidelity(fidelity: object) -> str:
    if fidelity not in FIDELITIES:
        raise ConfigError(f"fidelity: got {fidelity!r}; allowed: {', '.join(FIDELITIES)}")
    return str(fidelity)
