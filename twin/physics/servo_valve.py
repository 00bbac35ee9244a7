"""A 4/3 proportional servo valve, the part a valve-controlled drive throttles its flow with
(issue 33; pure functions; the drive that uses it is twin/physics/valve_drive.py).

Lands and openings. The spool position x_v is normalised to [-1, 1] (its full stroke); each of
the four lands P->A, B->T (open for x_v > 0) and P->B, A->T (open for x_v < 0) opens by::

    a(x_v) = clip((s x_v - o) / (1 - o), 0, 1),      s = +1 or -1 by the land

with the lap o (a fraction of the stroke: o > 0 overlapped, a dead band of |x_v| <= o; o < 0
underlapped, every land open by -o / (1 - o) at centre; o = 0 critically lapped).

Orifice. Each land passes q = k a f(dp), k = Q_N / sqrt(dp_N) from the datasheet's rated flow
Q_N per land at its rated drop dp_N (so Q_N = C_d A_max sqrt(2 dp_N / rho) whatever C_d, A and
rho are), and f the turbulent root sign(dp) sqrt(|dp|) beyond a transition drop dp_t, blended
inside it by the odd cubic that matches the root's value and slope at +-dp_t::

    f(dp) = sign(dp) sqrt(|dp|)                           |dp| >= dp_t
    f(dp) = (5/4) dp / sqrt(dp_t) - (1/4) dp^3 / dp_t^(5/2)   |dp| <  dp_t   (laminar near 0)

so the flow is exactly the orifice equation outside the transition, continuously
differentiable everywhere, and linear (laminar) through dp = 0. Internal leakage: a laminar
conductance c_l per land, c_l = Q_leak / (2 (p_N,leak)) from the datasheet's leakage Q_leak at
the supply pressure p_N,leak (two lands in series at centre).

Spool dynamics: the second-order system of a datasheet's bandwidth (the frequency of -90 deg
phase, f_90, which for a second-order system is its natural frequency) and damping ratio zeta::

    x_v'' = w^2 (u - x_v) - 2 zeta w x_v',   w = 2 pi f_90,   |u| <= 1

advanced by its exact discretisation for a command held over the step (zero-order hold:
[x_v, x_v']_(k+1) = Phi [x_v, x_v']_k + Gamma u_k, Phi = exp(A dt)).

Linearised (Merritt, Hydraulic Control Systems, 1967, sec. 5.2-5.4), for a symmetric, matched,
critically lapped valve at x_v > 0 with supply p_s, tank 0 and load pressure p_L = p_A - p_B,
the load flow Q_L = k x_v sqrt((p_s - p_L) / 2) gives the flow gain and the flow-pressure
coefficient::

    K_q = dQ_L/dx_v = k sqrt((p_s - p_L) / 2)
    K_c = -dQ_L/dp_L = k x_v / (2 sqrt(2 (p_s - p_L)))
    K_p = K_q / K_c = 2 (p_s - p_L) / x_v
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.core.config import Config, num
from twin.core.jit import njit

#: Datasheet units at the edge.
L_PER_MIN = 1e-3 / 60.0
BAR = 1e5


@dataclass(frozen=True, kw_only=True)
class ServoValve(Config):
    """A proportional 4/3 servo valve's datasheet (module doc), in the units a datasheet uses.
    Defaults: a typical NG6 proportional valve, 40 L/min per land at 35 bar, 100 Hz at -90 deg,
    critically lapped."""

    where = "servo_valve"
    rated_flow_L_per_min: float = num(40.0, "L/min", "Q_N: flow per land at the rated drop",
                                      0.0)
    rated_drop_bar: float = num(35.0, "bar", "dp_N: the drop per land Q_N is rated at (35 bar "
                                "per land is 70 bar across the valve)", 0.0)
    bandwidth_Hz: float = num(100.0, "Hz", "f_90: the frequency of -90 deg phase", 0.0)
    damping_ratio: float = num(0.7, "", "zeta of the spool's second-order response", 0.0)
    lap: float = num(0.0, "", "o: overlap (> 0) or underlap (< 0) as a fraction of the stroke",
                     -0.5, 0.5, lo_open=False)
    leakage_L_per_min: float = num(0.3, "L/min", "internal leakage at centre at leakage_at_bar",
                                   0.0, lo_open=False)
    leakage_at_bar: float = num(100.0, "bar", "the supply pressure the leakage is rated at",
                                0.0)
    transition_bar: float = num(0.5, "bar", "dp_t: below it the orifice flow turns laminar",
                                0.0)

    @property
    def k_m3_per_s_sqrt_Pa(self) -> float:
        """k = Q_N / sqrt(dp_N) per land, fully open [m^3/s/sqrt(Pa)]."""
        return self.rated_flow_L_per_min * L_PER_MIN / math.sqrt(self.rated_drop_bar * BAR)

    @property
    def leakage_m3_per_s_Pa(self) -> float:
        """c_l per land [m^3/(s*Pa)]: two lands in series carry Q_leak at the rated pressure."""
        return self.leakage_L_per_min * L_PER_MIN / (0.5 * self.leakage_at_bar * BAR)


@njit
def root_flow(dp: float, dp_t: float) -> float:
    """f(dp) of the module doc [sqrt(Pa)]: the turbulent root beyond +-dp_t, the matching odd
    cubic inside."""
    if dp >= dp_t:
        return math.sqrt(dp)
    if dp <= -dp_t:
        return -math.sqrt(-dp)
    s = math.sqrt(dp_t)
    return 1.25 * dp / s - 0.25 * dp * dp * dp / (dp_t * dp_t * s)


@njit
def root_slope(dp: float, dp_t: float) -> float:
    """d f / d dp of :func:`root_flow` [1/sqrt(Pa)]: 1 / (2 sqrt|dp|) beyond +-dp_t, the
    cubic's slope inside (continuous at +-dp_t)."""
    if dp >= dp_t or dp <= -dp_t:
        return 0.5 / math.sqrt(abs(dp))
    s = math.sqrt(dp_t)
    return 1.25 / s - 0.75 * dp * dp / (dp_t * dp_t * s)


@njit
def opening(x_v: float, sign: float, lap: float) -> float:
    """a(x_v) of a land that opens for sign * x_v > 0 (module doc), in [0, 1]."""
    return min(max((sign * x_v - lap) / (1.0 - lap), 0.0), 1.0)


@njit
def land_flows(x_v: float, p_s: float, p_t: float, p_a: float, p_b: float, k: float,
               lap: float, c_leak: float, dp_t: float) -> tuple[float, float, float, float]:
    """The four lands' flows [m^3/s], each positive in its direction: P->A, A->T, P->B, B->T
    (the orifice through the land's opening plus its laminar leakage)."""
    q_pa = k * opening(x_v, 1.0, lap) * root_flow(p_s - p_a, dp_t) + c_leak * (p_s - p_a)
    q_at = k * opening(x_v, -1.0, lap) * root_flow(p_a - p_t, dp_t) + c_leak * (p_a - p_t)
    q_pb = k * opening(x_v, -1.0, lap) * root_flow(p_s - p_b, dp_t) + c_leak * (p_s - p_b)
    q_bt = k * opening(x_v, 1.0, lap) * root_flow(p_b - p_t, dp_t) + c_leak * (p_b - p_t)
    return q_pa, q_at, q_pb, q_bt


def spool_matrices(valve: ServoValve, dt: float) -> tuple[float, ...]:
    """The spool's exact zero-order-hold discretisation over dt: (Phi_00, Phi_01, Phi_10,
    Phi_11, Gamma_0, Gamma_1) (the plant's Circuit.spool)."""
    from scipy.linalg import expm
    w = 2.0 * math.pi * valve.bandwidth_Hz
    a = np.array([[0.0, 1.0], [-w * w, -2.0 * valve.damping_ratio * w]])
    b = np.array([0.0, w * w])
    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2] = a * dt, b * dt
    e = expm(m)
    return tuple(float(v) for v in (e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2]))


@njit
def spool_step(sp: Any, x_v: float, v_v: float, u: float) -> tuple[float, float]:
    """The spool over one step under the command u, held (clipped to [-1, 1]), with ``sp``
    from :func:`spool_matrices`; the position stays within the stroke."""
    u = min(max(u, -1.0), 1.0)
    x1 = sp[0] * x_v + sp[1] * v_v + sp[4] * u
    v1 = sp[2] * x_v + sp[3] * v_v + sp[5] * u
    return min(max(x1, -1.0), 1.0), v1


def linear_coefficients(valve: ServoValve, x_v: float, p_s: float, p_l: float
                        ) -> tuple[float, float, float]:
    """Merritt's (K_q [m^3/s per unit stroke], K_c [m^3/(s*Pa)], K_p [Pa per unit stroke]) of
    a critically lapped valve at x_v > 0, supply p_s, tank 0, load pressure p_l (module doc)."""
    k = valve.k_m3_per_s_sqrt_Pa
    k_q = k * math.sqrt((p_s - p_l) / 2.0)
    k_c = k * x_v / (2.0 * math.sqrt(2.0 * (p_s - p_l)))
    return k_q, k_c, k_q / k_c
