"""The valve-controlled drive DDH replaces, as pure functions (``circuit.topology = "valve"``):
the same cylinder and mechanics, fed through a 4/3 servo valve (twin/physics/servo_valve.py)
from a constant-pressure supply, returning to a tank at p_T (issue 33).

Circuit. One pump on the motor of [plant.motor], its speed command held at the supply speed n_s
(the same drive model as the DDH's: the PI speed loop with its torque limit), lifts oil from the
tank into a supply line of capacitance C(p_S) = V_line / beta + V_g / (kappa p_S) (the oil of the
line, and a gas accumulator of precharge p_0 when given: V_g = V_0 (p_0 / p_S)^(1/kappa) above
p_0, its capacitance 0 below). The spool position x_v (the controller's command u through the
spool's second-order dynamics) opens the lands P->A, B->T (x_v > 0) or P->B, A->T (x_v < 0).
All pressures absolute [Pa]; Dp_S = p_S - p_T. With the flows [m^3/s]

    q_geo = eps n D_S,  q_leak,S = c_S Dp_S,  q_S = q_geo - q_leak,S       pump into the line
    eps = 1                                      (supply.pump = fixed)
    eps = clip((p_set - Dp_S) / band, 0, 1)      (compensated: p_set = supply.pressure_Pa;
                                                  load-sensing: p_set = min(max(p_A, p_B) - p_T
                                                  + margin, supply.pressure_Pa))
    q_rs = K_rs ramp(Dp_S - p_crack,S, w)        supply relief valve -> tank (p_crack,S =
                                                  pressure_Pa, + relief_above_Pa unless fixed)
    q_PA, q_AT, q_PB, q_BT                       the lands (servo_valve.land_flows)
    check and relief valves of each chamber to and from the tank, cylinder leakage: as in DDH

the states obey

    V_A/beta dp_A/dt = q_PA - q_AT + q_check,A - q_relief,A - q_i - q_e,A - A_A v
    V_B/beta dp_B/dt = q_PB - q_BT + q_check,B - q_relief,B + q_i - q_e,B + A_B v
    C(p_S)   dp_S/dt = q_S - q_PA - q_PB - q_rs

and the pump's shaft torque is T_p = eps D_S Dp_S / 2 pi. One step (:func:`step`) is linearly
implicit (Rosenbrock-Euler) in (p_A, p_B, p_S) with the exact Jacobian of the flows (the lands'
orifice slopes couple the three), every flow taken at the implicit pressures, so the oil that
leaves one volume is exactly the oil that enters the next.

Energy (:func:`accumulate`, the DDH's lines of twin/physics/energy.py plus the lands, the supply
pump and the supply line): each land q (p_bar_up - p_bar_down) dt, the supply pump's leakage
q_leak,S Dp_bar_S dt, the supply relief q_rs Dp_bar_S dt (with the chambers' relief valves), the
supply line's stored energy its port work p_bar_S (q_S - q_PA - q_PB - q_rs) dt, the tank's the
accumulator line (its port work), the shaft T_p w_s - Dp_bar_S q_geo to the scheme.
"""

from __future__ import annotations

import math
from typing import Any

from twin.core.errors import ConfigError
from twin.core.jit import njit
from twin.physics import energy as en
from twin.physics.hydraulics import chamber_valves, ramp
from twin.physics.servo_valve import opening, root_flow, root_slope, spool_matrices

#: The valve drive's own plant channels (twin/physics/coupling.py), zero in a DDH's rows.
VALVE_CHANNELS = (
    "p_supply",              # supply line pressure [Pa]
    "x_spool",               # spool position [-1, 1]
    "displacement_fraction",  # eps of the supply pump [0, 1]
    "q_valve_pa",            # land P->A [m^3/s]
    "q_valve_at",            # land A->T
    "q_valve_pb",            # land P->B
    "q_valve_bt",            # land B->T
    "q_supply",              # the supply pump's net flow into the line
    "q_supply_leak",         # its leakage
    "q_relief_supply",       # supply relief valve -> tank
)

#: Supply kinds as the compiled code reads them (Circuit.supply_kind).
SUPPLY_KINDS = {"fixed": 0, "compensated": 1, "load-sensing": 2}


def coefficients(c: Any, params: Any) -> Any:
    """The valve drive's coefficients (twin/physics/valve_drive.py): no pumps on the chambers,
    the tank the low side, the supply and the servo valve's numbers (a hydraulics.Circuit)."""
    from twin.physics.params import preset_of
    if preset_of(params) == "paper":
        raise ConfigError("plant.circuit.topology: got 'valve' in paper fidelity; allowed: "
                          "the valve drive in full fidelity (fidelity = 'full')")
    if c.air or params.thermal.enabled:
        raise ConfigError("plant: circuit.topology = 'valve' with fluid.model = 'entrained-air' "
                          "or thermal.enabled; allowed: the valve drive with a linear fluid and "
                          "no thermal twin (both are the DDH's, docs/model.md)")
    sup, sv = params.supply, params.servo_valve
    relief = sup.pump == "fixed"
    need = supply_torque_Nm(params)
    if params.motor.drive == "pi" and need > params.motor.torque_limit_Nm:
        raise ConfigError(f"plant.motor.torque_limit_Nm: got {params.motor.torque_limit_Nm:g} "
                          f"N*m for a supply that needs {need:g} N*m (D_S p_S / 2 pi); allowed: "
                          f">= {need:g}, or a smaller supply (valve_drive.sized_motor_keys "
                          "sizes the motor as compare-drives and tune do)")
    return c._replace(
        valve=True, d_a=0.0, d_b=0.0, c_pump_a=0.0, c_pump_b=0.0, c_drain_a=0.0,
        c_drain_b=0.0, acc_dynamic=False, acc_p_fixed=params.circuit.tank_pressure_Pa,
        supply_kind=SUPPLY_KINDS[sup.pump], k_v=sv.k_m3_per_s_sqrt_Pa, lap_v=sv.lap,
        c_lv=sv.leakage_m3_per_s_Pa, dpt_v=sv.transition_bar * 1e5,
        d_s=sup.displacement_m3_per_rev, c_s=sup.leakage_m3_per_s_Pa,
        n_supply=sup.speed_rev_per_s, p_set=sup.pressure_Pa,
        band=sup.compensator_band_Pa, margin=sup.margin_Pa,
        p_relief_s=sup.pressure_Pa + (0.0 if relief else sup.relief_above_Pa),
        k_relief_s=sup.relief_conductance_m3_per_s_Pa, v_line=sup.line_volume_m3,
        acc_s_v0=sup.accumulator_volume_m3, acc_s_p0=sup.accumulator_precharge_Pa,
        acc_s_inv_kappa=1.0 / params.accumulator.polytropic_index)


def supply_torque_Nm(params: Any) -> float:
    """The supply pump's torque at full displacement and the supply's pressure [N*m]."""
    return float(params.supply.displacement_m3_per_rev * params.supply.pressure_Pa
                 / (2.0 * math.pi))


def sized_motor_keys(params: Any) -> dict[str, float]:
    """The plant keys that size the motor (and its electrical data) to drive ``params``'s
    supply (scenario.with_changes sets them): rated torque the supply's
    (:func:`supply_torque_Nm`) at the supply's speed; torque limit, inertia in the DDH motor's
    proportions (limit / rated kept, inertia times the torque ratio); the electrical data
    scaled by the rated power ratio s so copper and iron losses are the same shares of rated
    power (rated current kept: k_t times the torque ratio, R times s; iron coefficients times
    s; R_th over s, so the rated point runs as hot)."""
    mo, el = params.motor, params.electrical
    t_r = supply_torque_Nm(params)
    r_t = t_r / mo.rated_torque_Nm
    s = r_t * params.supply.speed_rpm / mo.rated_speed_rpm
    return {"plant.motor.rated_torque_Nm": t_r,
            "plant.motor.rated_speed_rpm": params.supply.speed_rpm,
            "plant.motor.torque_limit_Nm": mo.torque_limit_Nm * r_t,
            "plant.motor.inertia_kg_m2": mo.inertia_kg_m2 * r_t,
            "plant.electrical.torque_constant_Nm_per_A": el.torque_constant_Nm_per_A * r_t,
            "plant.electrical.winding_resistance_ohm": el.winding_resistance_ohm * s,
            "plant.electrical.iron_loss_W_per_rad_s": el.iron_loss_W_per_rad_s * s,
            "plant.electrical.iron_loss_W_per_rad2_s2": el.iron_loss_W_per_rad2_s2 * s,
            "plant.electrical.thermal_resistance_K_per_W": el.thermal_resistance_K_per_W / s}


def with_spool(c: Any, params: Any, dt: float) -> Any:
    """A valve drive's circuit with its spool's discretisation over the plant's dt
    (servo_valve.spool_matrices); any other circuit as it is."""
    return c._replace(spool=spool_matrices(params.servo_valve, dt)) if c.valve else c


@njit
def displacement_fraction(c: Any, p_a: float, p_b: float, p_s: float) -> tuple[float, float]:
    """(eps, d eps / d p_S) of the supply pump (module doc)."""
    if c.supply_kind == 0:
        return 1.0, 0.0
    p_set = c.p_set
    if c.supply_kind == 2:
        p_set = min(max(p_a, p_b) - c.acc_p_fixed + c.margin, c.p_set)
    r = (p_set - (p_s - c.acc_p_fixed)) / c.band
    if r >= 1.0:
        return 1.0, 0.0
    if r <= 0.0:
        return 0.0, 0.0
    return r, -1.0 / c.band


@njit
def supply_capacitance(c: Any, p_s: float) -> float:
    """C(p_S) [m^3/Pa]: the line's oil, and the gas accumulator above its precharge."""
    cap = c.v_line / c.beta
    if c.acc_s_v0 > 0.0 and p_s > c.acc_s_p0:
        gas = c.acc_s_v0 * math.pow(c.acc_s_p0 / p_s, c.acc_s_inv_kappa)
        cap += gas * c.acc_s_inv_kappa / p_s
    return float(cap)


@njit
def pump_torque_Nm(c: Any, p_a: float, p_b: float, p_s: float) -> float:
    """T_p = eps D_S (p_S - p_T) / 2 pi [N*m]."""
    eps, _ = displacement_fraction(c, p_a, p_b, p_s)
    return float(eps * c.d_s * (p_s - c.acc_p_fixed) / (2.0 * math.pi))


@njit
def step(c: Any, dt: float, x1: float, v1: float, p_a: float, p_b: float, p_s: float,
         x_v: float, n: float, out: Any, at_q: int, at_v: int) -> tuple[float, float, float]:
    """One physics step of the chambers and the supply line (module doc): returns (p_A, p_B,
    p_S) at t_k+1; writes the chambers' valve and leakage flows into ``out[at_q:]``
    (twin.physics.hydraulics.FLOW_NAMES order, the pump slots 0) and the valve drive's flows
    into ``out[at_v:]`` (VALVE_CHANNELS order from eps) used over the step."""
    p_t = c.acc_p_fixed
    k = c.k_v
    # the lands: flows and slopes d q / d (upstream - downstream)
    a_pa, a_at = opening(x_v, 1.0, c.lap_v), opening(x_v, -1.0, c.lap_v)
    a_pb, a_bt = a_at, a_pa
    q_pa = k * a_pa * root_flow(p_s - p_a, c.dpt_v) + c.c_lv * (p_s - p_a)
    q_at = k * a_at * root_flow(p_a - p_t, c.dpt_v) + c.c_lv * (p_a - p_t)
    q_pb = k * a_pb * root_flow(p_s - p_b, c.dpt_v) + c.c_lv * (p_s - p_b)
    q_bt = k * a_bt * root_flow(p_b - p_t, c.dpt_v) + c.c_lv * (p_b - p_t)
    g_pa = k * a_pa * root_slope(p_s - p_a, c.dpt_v) + c.c_lv
    g_at = k * a_at * root_slope(p_a - p_t, c.dpt_v) + c.c_lv
    g_pb = k * a_pb * root_slope(p_s - p_b, c.dpt_v) + c.c_lv
    g_bt = k * a_bt * root_slope(p_b - p_t, c.dpt_v) + c.c_lv
    # the supply pump and its relief valve
    eps, deps = displacement_fraction(c, p_a, p_b, p_s)
    q_geo = eps * n * c.d_s
    q_leak = c.c_s * (p_s - p_t)
    g_geo = deps * n * c.d_s                      # d q_geo / d p_S
    r, s_rs = ramp(p_s - p_t - c.p_relief_s, c.w_relief)
    q_rs = c.k_relief_s * r
    g_rs = c.k_relief_s * s_rs
    # the chambers' valves to and from the tank, cylinder leakage
    q_ca, q_cb, q_ra, q_rb, s_ca, s_cb, s_ra, s_rb = chamber_valves(c, p_a, p_b, p_t)
    q_li = c.c_i * (p_a - p_b)
    q_ea, q_eb = c.c_e * p_a, c.c_e * p_b
    into_a = q_pa - q_at + q_ca - q_ra - q_li - q_ea - c.area_a * v1
    into_b = q_pb - q_bt + q_cb - q_rb + q_li - q_eb + c.area_b * v1
    into_s = q_geo - q_leak - q_pa - q_pb - q_rs
    k_a = c.beta / (c.v0_a + c.area_a * x1)
    k_b = c.beta / (c.v0_b + c.area_b * (c.stroke - x1))
    k_s = 1.0 / supply_capacitance(c, p_s)
    # G = d(into)/d(p_A, p_B, p_S); solve (I - dt diag(k) G) delta = dt diag(k) into
    gva = c.k_check * s_ca + c.k_relief * s_ra
    gvb = c.k_check * s_cb + c.k_relief * s_rb
    m11 = 1.0 + dt * k_a * (g_pa + g_at + gva + c.c_i + c.c_e)
    m12 = -dt * k_a * c.c_i
    m13 = -dt * k_a * g_pa
    m21 = -dt * k_b * c.c_i
    m22 = 1.0 + dt * k_b * (g_pb + g_bt + gvb + c.c_i + c.c_e)
    m23 = -dt * k_b * g_pb
    m31 = -dt * k_s * g_pa
    m32 = -dt * k_s * g_pb
    m33 = 1.0 + dt * k_s * (g_pa + g_pb + g_rs + c.c_s - g_geo)
    r1, r2, r3 = dt * k_a * into_a, dt * k_b * into_b, dt * k_s * into_s
    det = (m11 * (m22 * m33 - m23 * m32) - m12 * (m21 * m33 - m23 * m31)
           + m13 * (m21 * m32 - m22 * m31))
    d_a = (r1 * (m22 * m33 - m23 * m32) - m12 * (r2 * m33 - m23 * r3)
           + m13 * (r2 * m32 - m22 * r3)) / det
    d_b = (m11 * (r2 * m33 - m23 * r3) - r1 * (m21 * m33 - m23 * m31)
           + m13 * (m21 * r3 - r2 * m31)) / det
    d_s = (m11 * (m22 * r3 - r2 * m32) - m12 * (m21 * r3 - r2 * m31)
           + r1 * (m21 * m32 - m22 * m31)) / det
    # every flow at the implicit pressures
    out[at_q] = 0.0
    out[at_q + 1] = 0.0
    out[at_q + 2] = 0.0
    out[at_q + 3] = 0.0
    out[at_q + 4] = q_ca - c.k_check * s_ca * d_a
    out[at_q + 5] = q_cb - c.k_check * s_cb * d_b
    out[at_q + 6] = q_ra + c.k_relief * s_ra * d_a
    out[at_q + 7] = q_rb + c.k_relief * s_rb * d_b
    out[at_q + 8] = q_li + c.c_i * (d_a - d_b)
    out[at_q + 9] = q_ea + c.c_e * d_a
    out[at_q + 10] = q_eb + c.c_e * d_b
    out[at_q + 11] = 0.0
    out[at_q + 12] = 0.0
    out[at_v] = eps
    out[at_v + 1] = q_pa + g_pa * (d_s - d_a)
    out[at_v + 2] = q_at + g_at * d_a
    out[at_v + 3] = q_pb + g_pb * (d_s - d_b)
    out[at_v + 4] = q_bt + g_bt * d_b
    out[at_v + 5] = q_geo + g_geo * d_s - (q_leak + c.c_s * d_s)
    out[at_v + 6] = q_leak + c.c_s * d_s
    out[at_v + 7] = q_rs + g_rs * d_s
    return p_a + d_a, p_b + d_b, p_s + d_s


@njit
def accumulate(m: Any, c: Any, dr: Any, dt: float, e: Any, at_e: int, row: Any, at_q: int,
               at_v: int, x: float, v: float, x1: float, v1: float, p_a: float, p_b: float,
               p_a1: float, p_b1: float, p_s: float, p_s1: float, n0: float, n1: float,
               t_m: float, t_p: float, f_hyd: float, load: float, f_stop: float,
               f_friction: float) -> None:
    """Add step k's energy of every component (module doc; the slots of
    twin.physics.energy.ENERGY_CHANNELS from ``at_e``); the flows are ``row[at_q:]`` and
    ``row[at_v:]`` as :func:`step` wrote them."""
    w_s, friction = en.shaft_speed(dr, n0, n1)
    p_t = c.acc_p_fixed
    pa, pb, ps = 0.5 * (p_a + p_a1), 0.5 * (p_b + p_b1), 0.5 * (p_s + p_s1)
    q_ca, q_cb, q_ra, q_rb = row[at_q + 4], row[at_q + 5], row[at_q + 6], row[at_q + 7]
    q_li, q_ea, q_eb = row[at_q + 8], row[at_q + 9], row[at_q + 10]
    q_pa, q_at, q_pb, q_bt = row[at_v + 1], row[at_v + 2], row[at_v + 3], row[at_v + 4]
    q_sup, q_leak, q_rs = row[at_v + 5], row[at_v + 6], row[at_v + 7]
    q_geo = q_sup + q_leak
    vol_a = c.v0_a + c.area_a * x1
    vol_b = c.v0_b + c.area_b * (c.stroke - x1)
    oil = (vol_a * (p_a1 * p_a1 - p_a * p_a) + vol_b * (p_b1 * p_b1 - p_b * p_b)) / (
        2.0 * c.beta * dt)
    into_t = q_at + q_bt + q_rs + q_ra + q_rb - q_ca - q_cb - q_sup
    v_bar = 0.5 * (v + v1)
    piston_chambers = (pa * c.area_a - pb * c.area_b) * v1
    spring = 0.0 if m.general else m.spring * (x * v_bar - 0.5 * (x + x1) * v1)
    e[at_e + en.E_IN] += t_m * w_s * dt
    e[at_e + en.E_MOTOR_FRICTION] += friction * dt
    e[at_e + en.E_SUPPLY_PUMP] += q_leak * (ps - p_t) * dt
    e[at_e + en.E_LAND_PA] += q_pa * (ps - pa) * dt
    e[at_e + en.E_LAND_AT] += q_at * (pa - p_t) * dt
    e[at_e + en.E_LAND_PB] += q_pb * (ps - pb) * dt
    e[at_e + en.E_LAND_BT] += q_bt * (pb - p_t) * dt
    e[at_e + en.E_CHECK] += (q_ca * (p_t - pa) + q_cb * (p_t - pb)) * dt
    e[at_e + en.E_RELIEF] += (q_ra * (pa - p_t) + q_rb * (pb - p_t) + q_rs * (ps - p_t)) * dt
    e[at_e + en.E_LEAKAGE] += (q_li * (pa - pb) + q_ea * pa + q_eb * pb) * dt
    e[at_e + en.E_SEAL_FRICTION] -= f_friction * v_bar * dt
    e[at_e + en.E_DAMPING] += m.damping * v1 * v_bar * dt
    e[at_e + en.E_END_STOPS] -= f_stop * v_bar * dt
    e[at_e + en.E_OIL] += oil * dt
    e[at_e + en.E_SUPPLY_LINE] += ps * (q_sup - q_pa - q_pb - q_rs) * dt
    e[at_e + en.E_ACC] += p_t * into_t * dt
    e[at_e + en.E_PISTON] += f_hyd * v_bar * dt
    e[at_e + en.E_LOAD] += load * v_bar * dt
    e[at_e + en.E_SCHEME] += (t_p * w_s - (ps - p_t) * q_geo + piston_chambers
                              - f_hyd * v_bar + spring) * dt


def at_rest(c: Any, force_N: float, p_b0: float | None, p_a0: float | None
            ) -> tuple[float, float, float]:
    """(p_A, p_B, p_S) [Pa] of the valve drive at rest with the spool centred, the pump at its
    speed: p_B at ``p_b0`` (default: midway between the tank and the supply, where a centred
    valve's leakage holds a chamber), p_A at ``p_a0`` (default: the one that holds the piston
    force ``force_N``), p_S where the pump's flow equals the relief's and the lands' leakage.
    A force the supply cannot hold is a ConfigError naming the range."""
    from scipy.optimize import brentq
    p_t = c.acc_p_fixed

    def net(p_s: float, p_a: float, p_b: float) -> float:
        eps, _ = displacement_fraction(c, p_a, p_b, p_s)
        r, _ = ramp(p_s - p_t - c.p_relief_s, c.w_relief)
        return float(eps * c.n_supply * c.d_s - c.c_s * (p_s - p_t) - c.k_relief_s * r
                     - c.c_lv * (2.0 * p_s - p_a - p_b))

    p_a = p_b = p_t
    p_s = p_t
    for _ in range(3):                 # the chambers' leakage and the supply settle together
        p_s = brentq(net, p_t, p_t + c.p_relief_s + 1e9, args=(p_a, p_b), xtol=1e-6)
        p_b = 0.5 * (p_s + p_t) if p_b0 is None else p_b0
        p_a = (force_N + p_b * c.area_b) / c.area_a if p_a0 is None else p_a0
    if not p_t <= p_a <= p_s:
        lo, hi = p_t * c.area_a - p_b * c.area_b, p_s * c.area_a - p_b * c.area_b
        raise ConfigError(f"load: the force {force_N:g} N at rest needs p_A = {p_a / 1e5:g} bar "
                          f"with the supply at {p_s / 1e5:g} bar; allowed: {lo:g} to {hi:g} N, "
                          "or a higher supply.pressure_Pa")
    return p_a, p_b, p_s
