"""Position PID baseline: motor speed from the position error, filtered derivative, anti-windup.

    e = y_d - x
    n = Kp e + Ki z + Kd e_f',    e_f' = (e - w)/T_f,  w' = (e - w)/T_f     (first-order filter)
    z' = e, frozen while |n| sits at the speed limit and e would drive it further (anti-windup)

Gains: the paper gives none. ``TUNED_GAINS`` (committed in twin/control/pid_gains.json) come from
``scripts/tune_pid.py``: Nelder-Mead over log(Kp, Ki, Kd) minimising the RMS error on the
undisturbed simple sine (paper fidelity, 20 s), subject to a 6 dB gain margin: the loop with all
gains doubled must have every closed-loop eigenvalue in the left half plane on the linearised
``paper`` plant at x = 0, 0.1, 0.2 and 0.3 m (:func:`margin_ok`). They stay fixed in every scenario.
"""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from twin.params import PlantParams


def tuned_gains() -> dict[str, float]:
    """The committed gains: {"kp": rev/s per m, "ki": rev/s per m s, "kd": rev per m, "tf_s"}."""
    text = (resources.files("twin.control") / "pid_gains.json").read_text(encoding="utf-8")
    data = json.loads(text)
    return {k: float(data[k]) for k in ("kp", "ki", "kd", "tf_s")}


class PID:
    name = "pid"
    channels = ("pid_error", "pid_integral", "pid_derivative", "u")

    def __init__(self, *, kp: float, ki: float, kd: float, tf_s: float = 2e-3,
                 limit_rev_per_s: float = 50.0, period_s: float = 1e-4) -> None:
        self.kp, self.ki, self.kd, self.tf = kp, ki, kd, tf_s
        self.limit = limit_rev_per_s
        self.dt = period_s
        self.reset(None)

    def reset(self, plant: object) -> None:
        self.z = 0.0
        self.w = None
        self.signals = (0.0, 0.0, 0.0, 0.0)

    def update(self, t: float, x: float, v: float, a: float,
               ref: tuple[float, float, float, float] | None) -> float:
        e = ref[0] - x  # type: ignore[index]
        if self.w is None:
            self.w = e
        de = (e - self.w) / self.tf
        self.w += self.dt * de
        u_free = self.kp * e + self.ki * self.z + self.kd * de
        lim = self.limit
        u = lim if u_free > lim else (-lim if u_free < -lim else u_free)
        if u == u_free or (u_free > 0.0) != (e > 0.0):
            self.z += self.dt * e
        self.signals = (e, self.z, de, u)
        return u


def closed_loop_matrix(params: PlantParams, x: float, kp: float, ki: float, kd: float,
                       tf_s: float) -> np.ndarray:
    """State matrix of the linearised ``paper`` plant under this PID (reference 0).

    States: x, v, p_A, p_B, z (integral), w (derivative filter).
    """
    c, pumps, beta = params.cylinder, params.pumps, params.fluid.bulk_modulus_Pa
    aa, ab, m, b = c.area_a_m2, c.area_b_m2, c.mass_kg, c.damping_N_s_per_m
    ka, kb = beta / c.volume_a_m3(x), beta / c.volume_b_m3(x)
    ga = pumps.displacement_a_m3_per_rev * pumps.efficiency_a
    gb = pumps.displacement_b_m3_per_rev * pumps.efficiency_b
    # n = kp e + ki z + kd (e - w)/tf with e = -x
    n_row = np.array([-kp - kd / tf_s, 0.0, 0.0, 0.0, ki, -kd / tf_s])
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[1, 1], a[1, 2], a[1, 3] = -b / m, aa / m, -ab / m
    a[2] = ka * ga * n_row
    a[2, 1] -= ka * aa
    a[3] = -kb * gb * n_row
    a[3, 1] += kb * ab
    a[4, 0] = -1.0
    a[5, 0], a[5, 5] = -1.0 / tf_s, -1.0 / tf_s
    return a


def margin_ok(params: PlantParams, kp: float, ki: float, kd: float, tf_s: float,
              factor: float = 2.0) -> bool:
    """True when the loop with gains x ``factor`` is stable at x = 0, 0.1, 0.2, 0.3 m.

    The linear paper plant has one structural zero eigenvalue: the common pressure level, which
    neither pump nor piston can see (no leakage); it does not move the piston and is left out.
    """
    for x in (0.0, 0.1, 0.2, 0.3):
        eig = np.linalg.eigvals(closed_loop_matrix(params, x, factor * kp, factor * ki,
                                                   factor * kd, tf_s))
        eig = eig[np.abs(eig) > 1e-6]
        if np.max(eig.real) >= 0.0:
            return False
    return True
