"""The servo motor and its speed loop, as pure functions.

``full`` fidelity: a shaft of inertia J turning at n [rev/s] under the drive torque T_m and the pump
torque T_p (twin.physics.hydraulics.pump_torque_Nm)::

    2 pi J dn/dt = T_m - T_p - b 2 pi n
    T_m = sat(K_p 2 pi (n_c - n) + K_i 2 pi z, +-T_max),   dz/dt = n_c - n  (frozen in windup)
    n_c = sat(n_cmd, +-n_max)

with K_p = J w_bw and K_i = J w_bw^2 / 4 (w_bw = 2 pi f_bw): the loop 1/(J s) closed by this PI has
a double pole at w_bw/2 (critically damped) and a bandwidth near w_bw. A load the motor cannot
hold saturates T_m at T_max and the speed droops below the command.

``paper`` fidelity: the motor is ideal, n = n_cmd (the paper neglects its dynamics), and the torque
reported is the torque the pumps need. ``motor.drive`` chooses otherwise: ``ideal`` in either
fidelity (the command within the speed limit and, optionally, a slew limit: :func:`ideal_speed`),
``pi`` (the speed loop above) in either fidelity.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from twin.core.errors import ConfigError
from twin.core.jit import njit
from twin.physics.params import PlantParams

TWO_PI = 2.0 * math.pi


class Drive(NamedTuple):
    """Coefficients of the motor and its drive as plain floats (a named tuple, read by name in
    compiled code too). Made by :func:`drive`."""

    ideal: bool          # n follows the command (no speed loop)
    limited: bool        # the ideal drive keeps its speed and slew limits
    inertia: float
    kp: float
    ki: float
    torque_limit: float
    speed_limit: float
    slew_limit: float
    friction: float
    rated_torque: float


def drive(params: PlantParams) -> Drive:
    """The drive of ``params`` (module doc), its fidelity resolved into ``motor.drive``."""
    m = params.motor
    if m.drive == "auto":
        raise ConfigError("motor.drive: 'auto'; allowed: the plant resolved by a fidelity "
                          "preset (twin.physics.params.with_fidelity)")
    w_bw = TWO_PI * m.speed_loop_bandwidth_Hz
    return Drive(
        # motor.drive: unlimited (the paper's n = u) | ideal (with the limits) | pi
        ideal=m.drive in ("unlimited", "ideal"),
        limited=m.drive == "ideal",
        inertia=m.inertia_kg_m2, kp=m.inertia_kg_m2 * w_bw,
        ki=m.inertia_kg_m2 * w_bw * w_bw / 4.0, torque_limit=m.torque_limit_Nm,
        speed_limit=m.speed_limit_rev_per_s, slew_limit=m.slew_limit_rpm_per_s / 60.0,
        friction=m.friction_Nm_s_per_rad, rated_torque=m.rated_torque_Nm)


@njit
def rates(dr: Drive, n_cmd: float, n: float, z: float, pump_torque: float
          ) -> tuple[float, float, float]:
    """(dn/dt [rev/s^2], dz/dt [rev/s], T_m [N*m]) of the non-ideal drive (module doc)."""
    lim = dr.speed_limit
    n_c = lim if n_cmd > lim else (-lim if n_cmd < -lim else n_cmd)
    err = n_c - n
    t_free = TWO_PI * (dr.kp * err + dr.ki * z)
    t_max = dr.torque_limit
    if t_free > t_max:
        torque = t_max
        dz = err if err < 0.0 else 0.0      # anti-windup: integrate only out of saturation
    elif t_free < -t_max:
        torque = -t_max
        dz = err if err > 0.0 else 0.0
    else:
        torque = t_free
        dz = err
    dn = (torque - pump_torque - dr.friction * TWO_PI * n) / (TWO_PI * dr.inertia)
    return dn, dz, torque


@njit
def step(dr: Drive, dt: float, n_cmd: float, n: float, z: float, pump_torque: float
         ) -> tuple[float, float, float]:
    """Advance the shaft by ``dt`` (explicit Euler; w_bw dt = 0.13 at the defaults).

    Returns (n+, z+, T_m). For the non-ideal drive: the plant decides once that an ideal drive
    (``paper`` fidelity) takes the command, n = n_cmd, and never calls this.
    """
    dn, dz, torque = rates(dr, n_cmd, n, z, pump_torque)
    return n + dt * dn, z + dt * dz, torque


@njit
def ideal_speed(dr: Drive, dt: float, n_cmd: float, n: float) -> float:
    """The explicitly ideal drive: the command within +-n_max, moved from n by at most
    slew dt (no slew limit when it is 0)."""
    lim = dr.speed_limit
    n_c = lim if n_cmd > lim else (-lim if n_cmd < -lim else n_cmd)
    s = dr.slew_limit * dt
    if s > 0.0:
        n_c = n + s if n_c > n + s else (n - s if n_c < n - s else n_c)
    return n_c


def info(dr: Drive, valve: bool = False) -> dict[str, Any]:
    """The drive that runs, as a result reports it: ``kind`` ideal | pi, its limits (None:
    none; the paper's ideal motor has none, an explicitly ideal drive its speed limit, the PI
    drive both), the rated torque it is judged against (where the motor is modelled, the PI
    drive) and the limit of the controller's command: the speed limit [rev/s], or for the
    valve drive (whose motor holds the supply's speed) the spool's stroke, 1; ``command``
    what the controller commands: ``speed`` or the valve drive's ``spool``."""
    speed_limit = None if dr.ideal and not dr.limited else dr.speed_limit
    return {"kind": "ideal" if dr.ideal else "pi", "speed_limit_rev_per_s": speed_limit,
            "torque_limit_Nm": None if dr.ideal else dr.torque_limit,
            "rated_torque_Nm": None if dr.ideal else dr.rated_torque,
            "command_limit": 1.0 if valve else speed_limit,
            "command": "spool" if valve else "speed"}
