"""The DDH hydraulic circuit as pure functions: flows, valve laws, pressure derivatives.

No simulator lives here: every function takes the state, the inputs and a :class:`Circuit` of
coefficients and returns numbers, so the circuit can be tested alone, linearised, or integrated by
another solver (tests/physics/test_cross_check.py integrates it with scipy's Radau).

Circuit (paper Figure 1, DESIGN.md). Pump A moves oil from the accumulator into chamber A, pump B
from chamber B into the accumulator, both on one shaft turning at n [rev/s] (n > 0 extends).
All pressures absolute [Pa]. With the port flows (all [m^3/s])

    q_pump_a  = n D_A e_A - c_pA (p_A - p_acc)     into A        (paper eq. 5 when c_pA = 0)
    q_pump_b  = n D_B e_B + c_pB (p_B - p_acc)     out of B      (paper eq. 6 when c_pB = 0)
    q_check_x = K_cv ramp(p_acc - p_x - p_crack,cv)   accumulator -> chamber x
    q_relief_x = K_rv ramp(p_x - p_acc - p_crack,rv)  chamber x -> accumulator
    q_leak_internal = c_i (p_A - p_B)                 A -> B
    q_leak_external_x = c_e p_x                        chamber x -> outside
    q_drain_x = c_dx (p_x - p_case)                    pump x's case drain, chamber x -> outside

the chamber pressures obey (paper eqs. 1-4 with DESIGN.md's corrections)

    V_A(x)/beta dp_A/dt =  q_pump_a + q_check_a - q_relief_a - q_leak_internal
                          - q_leak_external_a - q_drain_a - A_A v
    V_B(x)/beta dp_B/dt = -q_pump_b + q_check_b - q_relief_b + q_leak_internal
                          - q_leak_external_b - q_drain_b + A_B v
    V_A = V_0A + A_A x,   V_B = V_0B + A_B (L - x)

and the accumulator gas volume V_g (p_acc = p_0 (V_0 / V_g)^kappa) shrinks by the net flow into it

    dV_g/dt = -(q_pump_b - q_pump_a + q_relief_a + q_relief_b - q_check_a - q_check_b).

Fidelities (:func:`circuit`): ``paper``, e = eta, no pump leakage, no valves, the accumulator
a constant pressure (exactly the corrected paper equations); ``full``, e = 1 with laminar pump
leakage from the stated volumetric efficiency, check and relief valves, a polytropic
accumulator. The valve-controlled drive's circuit is twin/physics/valve_drive.py.

The oil (``fluid.model``): ``linear`` keeps beta constant, as the paper. ``entrained-air`` is
the isothermal-liquid mixture of Simscape's Isothermal Liquid library (constant amount of
undissolved air) and of the Aalborg formula (Gholizadeh, Burton, Schoenau, Int. J. Fluid Power
13(1), 2012) without dissolution: a unit volume at the reference pressure p0 holds liquid
(1 - alpha) and air alpha, and at pressure p it fills

    v(p) = (1 - alpha) exp(-(p - p0)/beta_L) + alpha (p0/p)^(1/n)          (specific_volume)

so beta(p) = -v / (dv/dp) (bulk_modulus) falls from about beta_L at high pressure to about n p
near vacuum. Each chamber then carries its oil content s [m^3 at p0] (mass / density at p0) as
the state, ds/dt = q_net / v(p), and its pressure is the root of v(p) = V / s (pressure); when
V / s exceeds v(p_vap), the oil has cavitated and p = p_vap: a chamber pulled towards vacuum
neither stiffens nor falls below the vapour pressure, and oil mass is conserved exactly. Port
flows are volumetric at the chamber's pressure.

``ramp(d, w)``: 0 for d <= 0, d^2/(2w) for 0 < d < w, d - w/2 beyond: continuous in value and
slope, zero when closed, so a valve is smooth enough to integrate and exactly shut.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from twin.core.errors import ConfigError
from twin.core.jit import njit, njit_inline
from twin.physics.params import PlantParams, resolved

#: Port flows reported by :func:`evaluate`, in this order [m^3/s].
FLOW_NAMES = (
    "q_pump_a",            # net pump A flow into chamber A (geometric less leakage)
    "q_pump_b",            # net pump B flow out of chamber B (geometric plus leakage)
    "q_pump_leak_a",       # pump A internal leakage, chamber A side -> accumulator side
    "q_pump_leak_b",       # pump B internal leakage, chamber B side -> accumulator side
    "q_check_a",           # anti-cavitation check valve, accumulator -> A
    "q_check_b",           # anti-cavitation check valve, accumulator -> B
    "q_relief_a",          # relief valve, A -> accumulator
    "q_relief_b",          # relief valve, B -> accumulator
    "q_leak_internal",     # cylinder, A -> B
    "q_leak_external_a",   # cylinder, A -> outside
    "q_leak_external_b",   # cylinder, B -> outside
    "q_drain_a",           # pump A case drain, chamber A -> outside
    "q_drain_b",           # pump B case drain, chamber B -> outside
)


#: Positions in the tuple :func:`evaluate` returns: the rates, the chambers' conductances, the
#: flows (FLOWS to SLOPES), the valves' opening slopes and the chambers' stiffness beta / V.
DP_A, DP_B, DGAS, J_A, J_B, P_ACC, FLOWS = range(7)
SLOPES = FLOWS + len(FLOW_NAMES)
S_CHECK_A, S_CHECK_B, S_RELIEF_A, S_RELIEF_B, K_A, K_B = range(SLOPES, SLOPES + 6)


class Circuit(NamedTuple):
    """Coefficients of the circuit for one fidelity, as plain floats (read in the hot path;
    a named tuple, so compiled code reads them by name too). Made by :func:`circuit`."""

    beta: float
    area_a: float
    area_b: float
    v0_a: float
    v0_b: float
    stroke: float
    d_a: float
    d_b: float
    e_a: float
    e_b: float
    c_pump_a: float
    c_pump_b: float
    c_i: float
    c_e: float
    k_check: float
    p_check: float
    w_check: float
    k_relief: float
    p_relief: float
    w_relief: float
    acc_dynamic: bool
    acc_p0: float
    acc_v0: float
    acc_kappa: float
    acc_p_fixed: float
    c_drain_a: float
    c_drain_b: float
    p_case: float
    air: bool
    air_ratio: float
    air_p0: float
    air_inv_n: float
    p_vapour: float
    v_vapour: float
    # the valve drive (circuit.topology = "valve", twin/physics/valve_drive.py)
    valve: bool = False
    supply_kind: int = 0
    k_v: float = 0.0
    lap_v: float = 0.0
    c_lv: float = 0.0
    dpt_v: float = 1.0
    d_s: float = 0.0
    c_s: float = 0.0
    n_supply: float = 0.0
    p_set: float = 0.0
    band: float = 1.0
    margin: float = 0.0
    p_relief_s: float = 0.0
    k_relief_s: float = 0.0
    v_line: float = 1.0
    acc_s_v0: float = 0.0
    acc_s_p0: float = 1.0
    acc_s_inv_kappa: float = 1.0
    spool: tuple[float, ...] = (0.0,) * 6    # Phi (row-major), Gamma over the plant's dt


def circuit(params: PlantParams) -> Circuit:
    """The coefficients of ``params``, its fidelity resolved into its fields
    (twin.physics.params.with_fidelity: ``circuit.pump_flow``, ``valves``, ``accumulator``)."""
    if not resolved(params):
        raise ConfigError("plant: a field says 'auto'; allowed: the plant resolved by a "
                          "fidelity preset (twin.physics.params.with_fidelity)")
    cyl, pumps, acc, val = params.cylinder, params.pumps, params.accumulator, params.valves
    coefficient = pumps.leakage_from == "coefficient"
    acc_p_fixed = acc.initial_pressure_Pa
    e_a = e_b = 1.0
    c_pump_a = c_pump_b = 0.0
    if coefficient:                          # leakage given: geometric flow less leakage
        c_pump_a = pumps.leakage_coefficient_a_m3_per_s_Pa
        c_pump_b = pumps.leakage_coefficient_b_m3_per_s_Pa
    elif params.circuit.pump_flow == "scaled":       # q = n D eta (eqs. 5-6)
        e_a, e_b = pumps.efficiency_a, pumps.efficiency_b
    else:                                    # the laminar leakage of eta at the rated point
        n_rated = params.motor.rated_speed_rev_per_s
        c_pump_a = pumps.leakage_a_m3_per_s_Pa(n_rated)
        c_pump_b = pumps.leakage_b_m3_per_s_Pa(n_rated)
    valves = params.circuit.valves == "on"
    k_check = val.check_conductance_m3_per_s_Pa if valves else 0.0
    k_relief = val.relief_conductance_m3_per_s_Pa if valves else 0.0
    acc_dynamic = params.circuit.accumulator == "gas"
    if params.circuit.topology == "open":       # a tank: the low side at a fixed pressure
        acc_dynamic = False
        acc_p_fixed = params.circuit.tank_pressure_Pa
    fl = params.fluid
    c = Circuit(
        beta=fl.bulk_modulus_Pa, area_a=cyl.area_a_m2, area_b=cyl.area_b_m2,
        v0_a=cyl.dead_volume_a_m3, v0_b=cyl.dead_volume_b_m3, stroke=cyl.stroke_m,
        d_a=pumps.displacement_a_m3_per_rev, d_b=pumps.displacement_b_m3_per_rev,
        e_a=e_a, e_b=e_b, c_pump_a=c_pump_a, c_pump_b=c_pump_b,
        c_i=cyl.internal_leakage_m3_per_s_Pa, c_e=cyl.external_leakage_m3_per_s_Pa,
        k_check=k_check, p_check=val.check_cracking_Pa, w_check=val.check_transition_Pa,
        k_relief=k_relief, p_relief=val.relief_cracking_Pa, w_relief=val.relief_transition_Pa,
        acc_dynamic=acc_dynamic, acc_p0=acc.precharge_Pa, acc_v0=acc.volume_m3,
        acc_kappa=acc.polytropic_index, acc_p_fixed=acc_p_fixed,
        c_drain_a=pumps.case_drain_a_m3_per_s_Pa, c_drain_b=pumps.case_drain_b_m3_per_s_Pa,
        p_case=params.circuit.tank_pressure_Pa,
        air=fl.model == "entrained-air",
        air_ratio=fl.air_fraction / (1.0 - fl.air_fraction),     # air : liquid at p0
        air_p0=fl.air_reference_pressure_Pa, air_inv_n=1.0 / fl.air_polytropic_index,
        p_vapour=fl.vapour_pressure_Pa, v_vapour=0.0)
    if c.air:
        c = c._replace(v_vapour=float(specific_volume(c, c.p_vapour)))
    if params.circuit.topology == "valve":
        from twin.physics import valve_drive
        c = valve_drive.coefficients(c, params)
    return c


@njit
def specific_volume(c: Circuit, p: float) -> float:
    """v(p): the volume [m^3] that oil filling 1 m^3 at the reference pressure p0 fills at p
    (entrained-air model, module doc), normalised to liquid 1 at p0:
    exp(-(p - p0)/beta_L) + R (p0/p)^(1/n), R = alpha / (1 - alpha)."""
    return math.exp(-(p - c.air_p0) / c.beta) + c.air_ratio * math.pow(c.air_p0 / p, c.air_inv_n)


@njit
def bulk_modulus(c: Circuit, p: float) -> float:
    """Effective bulk modulus beta(p) = -v / (dv/dp) [Pa]; the constant beta in the linear model.

    -dv/dp = exp(-(p - p0)/beta_L) / beta_L + R p0^(1/n) / (n p^(1 + 1/n)).
    """
    if not c.air:
        return c.beta
    liquid = math.exp(-(p - c.air_p0) / c.beta)
    air = c.air_ratio * math.pow(c.air_p0 / p, c.air_inv_n)
    return (liquid + air) / (liquid / c.beta + air * c.air_inv_n / p)


@njit
def pressure(c: Circuit, v: float, p_guess: float) -> float:
    """The pressure [Pa] at which the oil fills v times its volume at p0: the root of
    specific_volume(p) = v, or the vapour pressure when v >= v(p_vapour) (cavitated).

    Newton's method from ``p_guess``; v(p) is convex and decreasing, so from below the root it
    converges monotonically, and a step that would land at or below p_vapour is halved back.
    It stops at 1e-13 relative or 1e-15 beta_L (what v, known to machine precision, fixes).
    """
    if v >= c.v_vapour:
        return c.p_vapour
    p = p_guess if p_guess > c.p_vapour else 2.0 * c.p_vapour
    for _ in range(100):
        liquid = math.exp(-(p - c.air_p0) / c.beta)
        air = c.air_ratio * math.pow(c.air_p0 / p, c.air_inv_n)
        step = (liquid + air - v) / (liquid / c.beta + air * c.air_inv_n / p)
        p_new = p + step
        if p_new <= c.p_vapour:
            p_new = 0.5 * (p + c.p_vapour)
        if abs(p_new - p) <= 1e-13 * p_new + 1e-15 * c.beta:   # (v is known to eps)
            return p_new
        p = p_new
    return p


@njit
def ramp(d: float, w: float) -> tuple[float, float]:
    """C1 valve opening ramp and its slope: 0 | d^2/(2w) | d - w/2 (see module doc)."""
    if d <= 0.0:
        return 0.0, 0.0
    if d < w:
        return 0.5 * d * d / w, d / w
    return d - 0.5 * w, 1.0


@njit
def accumulator_pressure(c: Circuit, gas_volume: float) -> float:
    """p_acc = p_0 (V_0 / V_g)^kappa; constant in ``paper`` fidelity."""
    if not c.acc_dynamic:
        return c.acc_p_fixed
    return c.acc_p0 * math.pow(c.acc_v0 / gas_volume, c.acc_kappa)


@njit
def chamber_valves(c: Circuit, p_a: float, p_b: float, p_low: float) -> tuple[float, ...]:
    """Each chamber's check valve (from the low side p_low, the accumulator or a tank) and
    relief valve (to it): (q_check_a, q_check_b, q_relief_a, q_relief_b) and their opening
    slopes, in that order."""
    r_ca, s_ca = ramp(p_low - p_a - c.p_check, c.w_check)
    r_cb, s_cb = ramp(p_low - p_b - c.p_check, c.w_check)
    r_ra, s_ra = ramp(p_a - p_low - c.p_relief, c.w_relief)
    r_rb, s_rb = ramp(p_b - p_low - c.p_relief, c.w_relief)
    return (c.k_check * r_ca, c.k_check * r_cb, c.k_relief * r_ra, c.k_relief * r_rb,
            s_ca, s_cb, s_ra, s_rb)


@njit_inline
def evaluate(c: Circuit, x: float, v: float, p_a: float, p_b: float, p_acc: float,
             n: float) -> tuple[float, ...]:
    """Right-hand side of the circuit at one state (p_acc from :func:`accumulator_pressure`).

    Returns ``(dp_a, dp_b, dgas, j_a, j_b, p_acc, *flows, s_cva, s_cvb, s_rva, s_rvb, k_a,
    k_b)`` where ``dp_*`` are [Pa/s], ``dgas`` [m^3/s] (the accumulator gas volume's rate),
    ``j_a = d(dp_a/dt)/dp_a`` and ``j_b = d(dp_b/dt)/dp_b`` [1/s] (the chambers' own
    conductance, <= 0, used by the semi-implicit step), the flows in :data:`FLOW_NAMES` order,
    the four valves' opening slopes d ramp / d dp [-] (times K = 0 without valves), k = beta / V
    of each chamber [Pa/m^3]."""
    q_pump_leak_a = c.c_pump_a * (p_a - p_acc)
    q_pump_leak_b = c.c_pump_b * (p_b - p_acc)
    q_pump_a = n * c.d_a * c.e_a - q_pump_leak_a
    q_pump_b = n * c.d_b * c.e_b + q_pump_leak_b
    (q_check_a, q_check_b, q_relief_a, q_relief_b, s_cva, s_cvb, s_rva,
     s_rvb) = chamber_valves(c, p_a, p_b, p_acc)        # (all 0 without valves: K = 0)
    g_a = c.k_check * s_cva + c.k_relief * s_rva
    g_b = c.k_check * s_cvb + c.k_relief * s_rvb
    q_leak_internal = c.c_i * (p_a - p_b)
    q_leak_external_a = c.c_e * p_a
    q_leak_external_b = c.c_e * p_b
    q_drain_a = c.c_drain_a * (p_a - c.p_case)
    q_drain_b = c.c_drain_b * (p_b - c.p_case)

    if c.air:
        beta_a, beta_b = bulk_modulus(c, p_a), bulk_modulus(c, p_b)
    else:
        beta_a = beta_b = c.beta
    k_a = beta_a / (c.v0_a + c.area_a * x)
    k_b = beta_b / (c.v0_b + c.area_b * (c.stroke - x))
    dp_a = k_a * (q_pump_a + q_check_a - q_relief_a - q_leak_internal - q_leak_external_a
                  - q_drain_a - c.area_a * v)
    dp_b = k_b * (-q_pump_b + q_check_b - q_relief_b + q_leak_internal - q_leak_external_b
                  - q_drain_b + c.area_b * v)
    j_a = -k_a * (c.c_pump_a + g_a + c.c_i + c.c_e + c.c_drain_a)
    j_b = -k_b * (c.c_pump_b + g_b + c.c_i + c.c_e + c.c_drain_b)
    if c.acc_dynamic:
        dgas = -(q_pump_b - q_pump_a + q_relief_a + q_relief_b - q_check_a - q_check_b)
    else:
        dgas = 0.0
    return (dp_a, dp_b, dgas, j_a, j_b, p_acc,
            q_pump_a, q_pump_b, q_pump_leak_a, q_pump_leak_b, q_check_a, q_check_b,
            q_relief_a, q_relief_b, q_leak_internal, q_leak_external_a, q_leak_external_b,
            q_drain_a, q_drain_b, s_cva, s_cvb, s_rva, s_rvb, k_a, k_b)


@njit_inline
def step(c: Circuit, dt: float, x1: float, v1: float, p_a: float, p_b: float, p_acc: float,
         gas: float, s_a: float, s_b: float, n: float, out: Any, at: int
         ) -> tuple[float, float, float, float, float]:
    """One physics step of the chambers and the accumulator, consistent in oil: returns
    (p_A, p_B, V_gas, s_A, s_B) at t_k+1 and writes the flows used over the step into
    ``out[at:at + len(FLOW_NAMES)]``.

    Linearly implicit (Rosenbrock-Euler) in the chamber pressures: with f = dp/dt and J its
    Jacobian in (p_A, p_B) at (x_k+1, v_k+1, p_k, n_k+1) (diagonal: each chamber's own
    conductance; off-diagonal: the cylinder's internal leakage c_i, which couples them)

        (I - dt J) delta = dt f,        p_k+1 = p_k + delta

    (``entrained-air``: delta is the pressure step implied by the same linearisation of the
    oil contents, s_k+1 = s_k + dt q_into / v(p_k), and p_k+1 follows from s_k+1.) Every
    port flow used over the step is the flow at the implicit pressures, q + (dq/dp) delta, so
    what leaves one volume is exactly what enters the other: the accumulator's gas volume
    advances by the same flows the chambers take (V_gas,k+1 = V_gas,k - dt q_into_acc), and oil
    in the chambers + oil in the accumulator + what leaked out is constant to round-off.
    """
    r = evaluate(c, x1, v1, p_a, p_b, p_acc, n)
    j_a, j_b, k_a, k_b = r[J_A], r[J_B], r[K_A], r[K_B]
    into_a, into_b, _ = port_flows(r[FLOWS:SLOPES])
    if c.air:                      # the contents' right-hand side, in pressure units
        g_a, g_b = dt * k_a * into_a, dt * k_b * into_b
    else:
        g_a, g_b = dt * r[DP_A], dt * r[DP_B]
    if c.c_i == 0.0:               # uncoupled: each chamber alone
        d_a = g_a / (1.0 - dt * j_a)
        d_b = g_b / (1.0 - dt * j_b)
    else:                          # the 2 x 2 system through the internal leakage
        m12, m21 = -dt * k_a * c.c_i, -dt * k_b * c.c_i
        m11, m22 = 1.0 - dt * j_a, 1.0 - dt * j_b
        det = m11 * m22 - m12 * m21
        d_a = (m22 * g_a - m12 * g_b) / det
        d_b = (m11 * g_b - m21 * g_a) / det
    q = r[FLOWS:SLOPES]
    q_pump_a = q[0] - c.c_pump_a * d_a
    q_pump_b = q[1] + c.c_pump_b * d_b
    q_check_a = q[4] - c.k_check * r[S_CHECK_A] * d_a
    q_check_b = q[5] - c.k_check * r[S_CHECK_B] * d_b
    q_relief_a = q[6] + c.k_relief * r[S_RELIEF_A] * d_a
    q_relief_b = q[7] + c.k_relief * r[S_RELIEF_B] * d_b
    q_li = q[8] + c.c_i * (d_a - d_b)
    out[at] = q_pump_a
    out[at + 1] = q_pump_b
    out[at + 2] = q[2] + c.c_pump_a * d_a
    out[at + 3] = q[3] + c.c_pump_b * d_b
    out[at + 4] = q_check_a
    out[at + 5] = q_check_b
    out[at + 6] = q_relief_a
    out[at + 7] = q_relief_b
    out[at + 8] = q_li
    out[at + 9] = q[9] + c.c_e * d_a
    out[at + 10] = q[10] + c.c_e * d_b
    out[at + 11] = q[11] + c.c_drain_a * d_a
    out[at + 12] = q[12] + c.c_drain_b * d_b
    gas1 = gas
    if c.acc_dynamic:
        gas1 = gas - dt * (q_pump_b - q_pump_a + q_relief_a + q_relief_b - q_check_a
                           - q_check_b)
    if not c.air:
        return p_a + d_a, p_b + d_b, gas1, s_a, s_b
    if c.c_i == 0.0:
        s_a1 = s_a + dt * into_a / specific_volume(c, p_a) / (1.0 - dt * j_a)
        s_b1 = s_b + dt * into_b / specific_volume(c, p_b) / (1.0 - dt * j_b)
    else:
        s_a1 = s_a + dt * (into_a + (j_a / k_a) * d_a + c.c_i * d_b) / specific_volume(c, p_a)
        s_b1 = s_b + dt * (into_b + (j_b / k_b) * d_b + c.c_i * d_a) / specific_volume(c, p_b)
    p_a1 = pressure(c, (c.v0_a + c.area_a * x1) / s_a1, p_a + dt * r[DP_A])
    p_b1 = pressure(c, (c.v0_b + c.area_b * (c.stroke - x1)) / s_b1, p_b + dt * r[DP_B])
    return p_a1, p_b1, gas1, s_a1, s_b1


def net_port_flows(flows: Any) -> tuple[Any, Any, Any]:
    """:func:`port_flows` of any sequence of FLOW_NAMES values (floats or arrays)."""
    return port_flows(tuple(flows))  # type: ignore[no-any-return]


@njit
def port_flows(flows: Any) -> tuple[float, float, float]:
    """Net port flow into chamber A, chamber B and the accumulator [m^3/s] from FLOW_NAMES values.

    Their sum is minus the external leakage and the case drains: the bookkeeping identity tested
    in the suite.
    """
    (q_pump_a, q_pump_b, _la, _lb, q_check_a, q_check_b, q_relief_a, q_relief_b,
     q_li, q_lea, q_leb, q_da, q_db) = flows
    into_a = q_pump_a + q_check_a - q_relief_a - q_li - q_lea - q_da
    into_b = -q_pump_b + q_check_b - q_relief_b + q_li - q_leb - q_db
    into_acc = -q_pump_a + q_pump_b + q_relief_a + q_relief_b - q_check_a - q_check_b
    return into_a, into_b, into_acc


def rest_pressures(c: Circuit, force_N: float, p_low: float) -> tuple[float, float]:
    """(p_A, p_B) [Pa] that hold the hydraulic force ``force_N`` = p_A A_A - p_B A_B at rest
    with every valve shut: p_B as near the low-side pressure p_low (accumulator or tank) as the
    window [p_low - check cracking, p_low + relief cracking] of both chambers allows (p_B =
    p_low when p_A then lies in it; else the nearest p_B that puts p_A on the window's edge,
    where the valve is exactly shut). Without valves (paper fidelity): p_B = p_low. A force no
    pair in the window holds is a ConfigError."""
    aa, ab = c.area_a, c.area_b
    if c.k_check == 0.0:
        return (force_N + p_low * ab) / aa, p_low
    lo, hi = p_low - c.p_check, p_low + c.p_relief
    b_lo = max(lo, (aa * lo - force_N) / ab)
    b_hi = min(hi, (aa * hi - force_N) / ab)
    if b_lo > b_hi:
        raise ConfigError(
            f"load: the force {force_N:g} N needed at rest cannot be held with every valve shut "
            f"(both chambers within [{lo / 1e5:g}, {hi / 1e5:g}] bar); allowed: "
            f"{aa * lo - ab * hi:g} to {aa * hi - ab * lo:g} N, or give p_a0_bar and p_b0_bar")
    p_b = min(max(p_low, b_lo), b_hi)
    p_a = min(max((force_N + p_b * ab) / aa, lo), hi)   # on the edge exactly, not by round-off
    return p_a, p_b


@njit
def pump_torque_Nm(c: Circuit, p_a: float, p_b: float, p_acc: float) -> float:
    """Shaft torque the two pumps need [N*m]: (D_A (p_A - p_acc) - D_B (p_B - p_acc)) / 2 pi.

    Pump A lifts oil from p_acc to p_A; pump B takes it from p_B to p_acc. Mechanical losses are
    not modelled (the efficiency is volumetric).
    """
    return (c.d_a * (p_a - p_acc) - c.d_b * (p_b - p_acc)) / (2.0 * math.pi)
