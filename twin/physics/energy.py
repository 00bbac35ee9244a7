"""Where the energy goes: the power of every component, integrated at every physics step, and the
balance that closes to the shaft input (docs/model.md "Energy per component").

Every pressure is absolute, so every energy is the work p dV against vacuum; a flow leaving the
circuit (external leakage, case drains) takes its whole p dV with it and counts as a loss.

The coupled step (twin/physics/coupling.py) advances the parts one after the other, so the two
sides of a port do not see the same power: the pumps' torque is that of the pressures at t_k while
their flows run at the implicit pressures; MuJoCo moves the piston under the force of t_k with
v_k+1, while the chambers' volumes change with v_k+1 at their mid-step pressures. Each part's
own balance is exact in the discrete scheme (below); the differences at the ports are the
coupling's numerical work, reported as their own line (``scheme``), which shrinks as dt.

Per physics step of length dt, with p_bar = (p_k + p_k+1) / 2 of each chamber and of the
accumulator, v_bar = (v_k + v_k+1) / 2, w = 2 pi n and Dp_x = p_bar_x - p_bar_acc:

* input: T_m w_s dt, w_s the shaft's speed over the step: (w_k + w_k+1)/2 for the PI drive
  (its explicit Euler step makes 1/2 J (w_k+1^2 - w_k^2) = (T_m - T_p - b w_k) w_s dt exactly),
  w_k+1 for the ideal drive (no inertia; the flows run at n_k+1);
* motor friction: b w_k w_s dt; shaft: 1/2 J w^2 (stored);
* pumps (volumetric loss; no mechanical loss is modelled, twin.physics.hydraulics.pump_torque_Nm):
  pump A ((1 - e_A) n D_A + q_leak,A) Dp_A dt, pump B (-(1 - e_B) n D_B + q_leak,B) Dp_B dt;
  their hydraulic output Dp_A q_pump,A - Dp_B q_pump,B (a negative volumetric loss is the
  paper's flow-scaling efficiency with the pump motoring);
* check valves q (p_bar_acc - p_bar_x) dt, relief valves q (p_bar_x - p_bar_acc) dt, cylinder
  leakage q_i (p_bar_A - p_bar_B) + q_e,x p_bar_x, case drains q_d,x p_bar_x (all dt);
* the oil: the chambers' compression, V_x(x_k+1) (p_k+1^2 - p_k^2) / (2 beta) each (linear
  fluid: the chamber step V/beta (p_k+1 - p_k) = dt (q_in - A v_k+1) times p_bar; entrained air:
  the port work p_bar (q_in -/+ A v_k+1) dt);
* the accumulator: p_bar_acc q_in,acc dt at its port; stored: the polytropic gas energy
  (p V_g - p_0 V_0) / (kappa - 1) (p_0 V_0 ln(V_0 / V_g) at kappa = 1), the trapezoid's
  difference from it counted as scheme; a fixed-pressure accumulator or tank: its port work;
* mechanics (the slide): the piston force of t_k times v_bar (what MuJoCo's step M (v_k+1 - v_k)
  = dt (F_h - B v_k+1 - k x_k - F + F_c) turns into 1/2 M (v_k+1^2 - v_k^2)), damping B v_k+1
  v_bar dt, spring 1/2 k x^2 (stored), seal friction and end stops -F_c v_bar dt, the load
  F v_bar dt (work out);
* a mechanism (the boom): the same piston and load work at the slide, its stored energy
  MuJoCo's kinetic + potential (mj_energyVel, mj_energyPos) at the start and the end; what is
  left (the soft closure of the linkage, the payload's attach and release) is its own line;
* scheme: T_p w_s - (hydraulic output + volumetric loss) at the pumps, (p_bar_A A_A - p_bar_B
  A_B) v_k+1 - F_h,k v_bar at the piston, k x_k v_bar - k (x_k + x_k+1)/2 v_k+1 at the spring.

The cumulative energies ride in the plant row as ENERGY_CHANNELS (their value at t_k, before
step k), so a result holds them at every recorded row and a recording draws the mean power of
each component between rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.core.jit import njit, njit_inline

#: Cumulative energies [J] integrated in the step (plant state and row), in this order.
ENERGY_CHANNELS = (
    "energy_input_J",          # shaft input T_m w
    "energy_motor_friction_J",
    "energy_pump_a_J",         # volumetric losses
    "energy_pump_b_J",
    "energy_drains_J",         # pump case drains
    "energy_check_valves_J",
    "energy_relief_valves_J",
    "energy_cylinder_leakage_J",
    "energy_seal_friction_J",
    "energy_damping_J",
    "energy_end_stops_J",
    "energy_oil_J",            # compression of the oil in both chambers
    "energy_accumulator_port_J",
    "energy_piston_J",         # F_h,k v_bar: delivered to the mechanics
    "energy_load_J",           # work on the load
    "energy_scheme_J",         # the coupling's numerical work at the ports
    # the valve drive's (twin/physics/valve_drive.py; zero in a DDH)
    "energy_land_pa_J",        # throttling across each land of the servo valve
    "energy_land_at_J",
    "energy_land_pb_J",
    "energy_land_bt_J",
    "energy_supply_pump_J",    # the supply pump's volumetric loss
    "energy_supply_line_J",    # stored in the supply line (oil, gas accumulator)
)
N_ENERGY = len(ENERGY_CHANNELS)
(E_IN, E_MOTOR_FRICTION, E_PUMP_A, E_PUMP_B, E_DRAINS, E_CHECK, E_RELIEF, E_LEAKAGE,
 E_SEAL_FRICTION, E_DAMPING, E_END_STOPS, E_OIL, E_ACC, E_PISTON, E_LOAD,
 E_SCHEME, E_LAND_PA, E_LAND_AT, E_LAND_PB, E_LAND_BT, E_SUPPLY_PUMP,
 E_SUPPLY_LINE) = range(N_ENERGY)


@njit
def shaft_speed(dr: Any, n0: float, n1: float) -> tuple[float, float]:
    """(w_s [rad/s], the motor friction's power [W]) over a step from n0 to n1 [rev/s] (module
    doc): the PI drive's mean speed, the ideal drive's new one (no inertia, no friction)."""
    if dr.ideal:
        return 2.0 * math.pi * n1, 0.0
    w_s = math.pi * (n0 + n1)
    return w_s, dr.friction * 2.0 * math.pi * n0 * w_s


@njit_inline
def accumulate(m: Any, c: Any, dr: Any, dt: float, energy: Any, at_e: int, row: Any, at_q: int,
               x: float, v: float, x1: float, v1: float, p_a: float, p_b: float, p_a1: float,
               p_b1: float, p_acc: float, p_acc1: float, n0: float, n1: float, t_m: float,
               t_p: float, f_hyd: float, load: float, f_stop: float, f_friction: float) -> None:
    """Add step k's energy of every component (module doc) to ``energy[at_e:at_e + N_ENERGY]``;
    the flows used over the step are ``row[at_q:]`` (twin.physics.hydraulics.FLOW_NAMES order)."""
    w_s, friction = shaft_speed(dr, n0, n1)
    pa, pb, pc = 0.5 * (p_a + p_a1), 0.5 * (p_b + p_b1), 0.5 * (p_acc + p_acc1)
    dpa, dpb = pa - pc, pb - pc
    q_pa, q_pb, q_la, q_lb = row[at_q], row[at_q + 1], row[at_q + 2], row[at_q + 3]
    q_ca, q_cb, q_ra, q_rb = row[at_q + 4], row[at_q + 5], row[at_q + 6], row[at_q + 7]
    q_li, q_ea, q_eb, q_da, q_db = (row[at_q + 8], row[at_q + 9], row[at_q + 10],
                                    row[at_q + 11], row[at_q + 12])
    hyd = dpa * q_pa - dpb * q_pb
    loss_a = ((1.0 - c.e_a) * n1 * c.d_a + q_la) * dpa
    loss_b = (-(1.0 - c.e_b) * n1 * c.d_b + q_lb) * dpb
    vol_a = c.v0_a + c.area_a * x1
    vol_b = c.v0_b + c.area_b * (c.stroke - x1)
    if c.air:
        into_a = q_pa + q_ca - q_ra - q_li - q_ea - q_da
        into_b = -q_pb + q_cb - q_rb + q_li - q_eb - q_db
        oil = pa * (into_a - c.area_a * v1) + pb * (into_b + c.area_b * v1)
    else:
        oil = (vol_a * (p_a1 * p_a1 - p_a * p_a) + vol_b * (p_b1 * p_b1 - p_b * p_b)) / (
            2.0 * c.beta * dt)
    into_acc = -q_pa + q_pb + q_ra + q_rb - q_ca - q_cb
    v_bar = 0.5 * (v + v1)
    piston_chambers = (pa * c.area_a - pb * c.area_b) * v1
    spring = 0.0 if m.general else m.spring * (x * v_bar - 0.5 * (x + x1) * v1)
    e = energy
    e[at_e + E_IN] += t_m * w_s * dt
    e[at_e + E_MOTOR_FRICTION] += friction * dt
    e[at_e + E_PUMP_A] += loss_a * dt
    e[at_e + E_PUMP_B] += loss_b * dt
    e[at_e + E_DRAINS] += (q_da * pa + q_db * pb) * dt
    e[at_e + E_CHECK] += (q_ca * (pc - pa) + q_cb * (pc - pb)) * dt
    e[at_e + E_RELIEF] += (q_ra * dpa + q_rb * dpb) * dt
    e[at_e + E_LEAKAGE] += (q_li * (pa - pb) + q_ea * pa + q_eb * pb) * dt
    e[at_e + E_SEAL_FRICTION] -= f_friction * v_bar * dt
    e[at_e + E_DAMPING] += m.damping * v1 * v_bar * dt
    e[at_e + E_END_STOPS] -= f_stop * v_bar * dt
    e[at_e + E_OIL] += oil * dt
    e[at_e + E_ACC] += pc * into_acc * dt
    e[at_e + E_PISTON] += f_hyd * v_bar * dt
    e[at_e + E_LOAD] += load * v_bar * dt
    e[at_e + E_SCHEME] += (t_p * w_s - hyd - loss_a - loss_b + piston_chambers
                           - f_hyd * v_bar + spring) * dt


# -- the balance (Python: at the end of a run, or between two recorded rows) -------------------

#: The lines of a balance, in the order of its table: (line, group).
LINES = (
    ("input", "input"),
    ("motor friction", "loss"), ("pump A", "loss"), ("pump B", "loss"),
    ("supply pump", "loss"), ("land P-A", "loss"), ("land A-T", "loss"),
    ("land P-B", "loss"), ("land B-T", "loss"),
    ("case drains", "loss"), ("check valves", "loss"), ("relief valves", "loss"),
    ("cylinder leakage", "loss"), ("seal friction", "loss"), ("damping", "loss"),
    ("end stops", "loss"), ("linkage", "loss"),
    ("shaft", "stored"), ("oil", "stored"), ("supply line", "stored"), ("accumulator", "stored"),
    ("moving mass", "stored"),
    ("spring", "stored"), ("mechanism", "stored"),
    ("load", "work"),
    ("scheme", "scheme"),
)


#: The lines grouped for tables and pictures (label, lines): every line but the input in
#: exactly one group (twin.analysis.energy_report's bars, twin.experiments.compare_drives).
GROUPS = (
    ("motor friction", ("motor friction",)),
    ("pumps (volumetric)", ("pump A", "pump B", "case drains", "supply pump")),
    ("throttling (valve lands)", ("land P-A", "land A-T", "land P-B", "land B-T")),
    ("relief valves", ("relief valves",)),
    ("check valves", ("check valves",)),
    ("cylinder (leakage, friction, damping, stops)",
     ("cylinder leakage", "seal friction", "damping", "end stops", "linkage")),
    ("stored (shaft, oil, supply, accumulator, mass)",
     ("shaft", "oil", "supply line", "accumulator", "moving mass", "spring", "mechanism")),
    ("work on the load", ("load",)),
    ("scheme (numerical)", ("scheme",)),
)

#: The lines' keys in a balance's dict and the metrics (``energy_<key>_J``).
LINE_KEYS = tuple(line.lower().replace(" ", "_").replace("-", "_") for line, _ in LINES)


@dataclass(frozen=True)
class Stored:
    """The energies [J] a state holds that its history does not need: the shaft's and the moving
    mass's kinetic energy, the spring's, the accumulator gas's, a mechanism's kinetic +
    potential (MuJoCo's)."""

    shaft: float
    moving_mass: float
    spring: float
    gas: float
    mechanism: float


def gas_energy_J(p0: float, v0: float, kappa: float, gas_m3: float) -> float:
    """Polytropic gas energy relative to its precharge state: the work to compress it from V_0 to
    V_g, (p V_g - p_0 V_0) / (kappa - 1), p = p_0 (V_0 / V_g)^kappa (p_0 V_0 ln(V_0 / V_g) when
    kappa = 1)."""
    if abs(kappa - 1.0) < 1e-12:
        return p0 * v0 * math.log(v0 / gas_m3)
    p = p0 * math.pow(v0 / gas_m3, kappa)
    return (p * gas_m3 - p0 * v0) / (kappa - 1.0)


@dataclass(frozen=True)
class Balance:
    """Energy per component over an interval [J] (``lines``: LINES order), with the closure
    input - losses - stored - work - scheme (``closure_J``)."""

    lines: dict[str, float]
    groups: dict[str, str]
    duration_s: float

    @property
    def input_J(self) -> float:
        return self.lines["input"]

    def total(self, group: str) -> float:
        return self._totals().get(group, 0.0)

    def _totals(self) -> dict[str, float]:
        """Every group's total [J]: the sum of its lines in their order, in one pass."""
        parts: dict[str, list[float]] = {g: [] for g in ("loss", "stored", "work", "scheme")}
        for k, v in self.lines.items():
            parts.setdefault(self.groups[k], []).append(v)
        return {g: float(sum(vs)) for g, vs in parts.items()}

    def _closure(self, totals: dict[str, float]) -> float:
        return self.input_J - sum(totals[g] for g in ("loss", "stored", "work", "scheme"))

    @property
    def closure_J(self) -> float:
        return self._closure(self._totals())

    def _relative(self, closure: float) -> float:
        scale = max(abs(self.input_J), sum(abs(v) for v in self.lines.values()), 1e-300)
        return abs(closure) / scale

    @property
    def closure_relative(self) -> float:
        """|closure| over the largest of |input| and the summed magnitudes of all lines (the
        scale round-off works at)."""
        return self._relative(self.closure_J)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: every line [J], the group totals, the closure and the losses' share."""
        out: dict[str, Any] = {f"{key}_J": self.lines[line]
                               for key, (line, _) in zip(LINE_KEYS, LINES, strict=True)}
        totals = self._totals()
        for g in ("loss", "stored", "work", "scheme"):
            out[f"total_{g}_J"] = totals[g]
        out["closure_J"] = closure = self._closure(totals)
        out["closure_relative"] = self._relative(closure)
        out["duration_s"] = self.duration_s
        return out

    def table(self) -> str:
        """The loss table: J and % of the input, per component and group."""
        inp = self.input_J

        def pct(v: float) -> str:
            return f"{100.0 * v / inp:8.3f} %" if abs(inp) > 0 else ""
        rows = [f"{'component':<18} {'group':<7} {'energy [J]':>14}  {'of input':>10}"]
        for k, v in self.lines.items():
            if v != 0.0 or k == "input":
                rows.append(f"{k:<18} {self.groups[k]:<7} {v:14.6g}  {pct(v):>10}")
        for g in ("loss", "stored", "work", "scheme"):
            rows.append(f"{'total ' + g:<18} {'':<7} {self.total(g):14.6g}  "
                        f"{pct(self.total(g)):>10}")
        rows.append(f"{'closure':<18} {'':<7} {self.closure_J:14.3g}  "
                    f"({self.closure_relative:.2g} of the scale)")
        return "\n".join(rows)


def stored_at(coefficients: dict[str, Any], x: float, v: float, n: float, p_acc: float
              ) -> Stored:
    """The stored energies of the slide at a recorded row (x [m], v [m/s], n [rev/s], p_acc
    [Pa]) from a result's ``meta["energy_coefficients"]``
    (twin.physics.plant.Plant.energy_coefficients;
    the gas volume from p_acc by the polytropic law)."""
    k = coefficients
    w = 2.0 * math.pi * n
    gas = 0.0
    if k["acc_dynamic"]:
        volume = k["acc_v0"] * math.pow(k["acc_p0"] / p_acc, 1.0 / k["acc_kappa"])
        gas = gas_energy_J(k["acc_p0"], k["acc_v0"], k["acc_kappa"], volume)
    return Stored(shaft=0.5 * k["inertia"] * w * w, moving_mass=0.5 * k["mass"] * v * v,
                  spring=0.5 * k["spring"] * x * x, gas=gas, mechanism=0.0)


def between(result: Any, t0_s: float, t1_s: float) -> Balance:
    """The balance between the recorded rows nearest t0_s and t1_s of a result of the slide
    (a cycle of a periodic reference, say); a mechanism's stored energy is known only at the
    start and end of its run (``meta["energy"]``)."""
    from twin.core.errors import ConfigError
    k = result.meta.get("energy_coefficients")
    if k is None or k["general"]:
        raise ConfigError("energy between two instants: needs a run of the slide "
                          "(model/ddh.xml); a mechanism's balance is its whole run's")
    t = result.t
    i0, i1 = (int(np.argmin(np.abs(t - ts))) for ts in (t0_s, t1_s))
    if i1 <= i0:
        raise ConfigError(f"energy between: got t0 = {t0_s:g} s, t1 = {t1_s:g} s; allowed: two "
                          "instants of the run at least one recorded row apart, t0 < t1")
    e = np.array([result[name] for name in ENERGY_CHANNELS])

    def at(i: int) -> Stored:
        return stored_at(k, float(result["x"][i]), float(result["v"][i]), float(result["n"][i]),
                         float(result["p_acc"][i]))
    return balance(e[:, i1], e[:, i0], at(i1), at(i0), float(t[i1] - t[i0]),
                   bool(k["acc_dynamic"]), False)


def balance(e1: Any, e0: Any, s1: Stored, s0: Stored, duration_s: float,
            acc_dynamic: bool, general: bool) -> Balance:
    """The balance between two instants from the cumulative energies e0, e1 (ENERGY_CHANNELS)
    and the stored energies s0, s1 there."""
    d = np.asarray(e1, dtype=float) - np.asarray(e0, dtype=float)
    gas = (s1.gas - s0.gas) if acc_dynamic else float(d[E_ACC])
    scheme = float(d[E_SCHEME]) + (float(d[E_ACC]) - gas)
    mech = s1.mechanism - s0.mechanism
    mass = s1.moving_mass - s0.moving_mass
    spring = s1.spring - s0.spring
    linkage = 0.0
    if general:        # the mechanism's remainder: what reached it and did not stay in it
        linkage = float(d[E_PISTON] - d[E_DAMPING] - d[E_LOAD] - d[E_SEAL_FRICTION]
                        - d[E_END_STOPS]) - mech
    lines = {
        "input": float(d[E_IN]), "motor friction": float(d[E_MOTOR_FRICTION]),
        "pump A": float(d[E_PUMP_A]), "pump B": float(d[E_PUMP_B]),
        "supply pump": float(d[E_SUPPLY_PUMP]), "land P-A": float(d[E_LAND_PA]),
        "land A-T": float(d[E_LAND_AT]), "land P-B": float(d[E_LAND_PB]),
        "land B-T": float(d[E_LAND_BT]),
        "case drains": float(d[E_DRAINS]), "check valves": float(d[E_CHECK]),
        "relief valves": float(d[E_RELIEF]), "cylinder leakage": float(d[E_LEAKAGE]),
        "seal friction": float(d[E_SEAL_FRICTION]), "damping": float(d[E_DAMPING]),
        "end stops": float(d[E_END_STOPS]), "linkage": linkage,
        "shaft": s1.shaft - s0.shaft, "oil": float(d[E_OIL]),
        "supply line": float(d[E_SUPPLY_LINE]), "accumulator": gas,
        "moving mass": mass, "spring": spring, "mechanism": mech,
        "load": float(d[E_LOAD]), "scheme": scheme,
    }
    return Balance(lines, dict(LINES), duration_s)


def from_dict(d: dict[str, Any]) -> Balance:
    """A balance from its :meth:`Balance.as_dict` (a result's ``meta["energy"]``)."""
    lines = {line: float(d[f"{key}_J"]) for key, (line, _) in zip(LINE_KEYS, LINES, strict=True)}
    return Balance(lines, dict(LINES), float(d["duration_s"]))
