"""The boom linkage of model/boom.xml: cylinder length against boom angle, and back.

In the vertical x-z plane the boom turns about O by the angle theta (from horizontal, up
positive); its rod pin R sits at distance d from O, at the angle alpha to the boom's axis; the
barrel turns about B. With O - B = c (cos beta, sin beta) and u = theta + alpha - beta, the law of
cosines gives the pin-to-pin length of the cylinder

    L^2 = c^2 + d^2 + 2 c d cos u                                             (length)

and, differentiating L L' = -c d sin u twice,

    L'   = -c d sin u / L          (the cylinder's lever arm about O: dL/dtheta, virtual work)
    L''  = (-c d cos u - L'^2) / L
    L''' = (c d sin u - 3 L' L'') / L

The slide coordinate is x = L - L_min (L_min: pin to pin, fully retracted). A boom-angle
reference theta(t) becomes the cylinder reference x(t) with exact derivatives by the chain rule
(:class:`BoomReference`). Every number is read from the compiled model (its sites at qpos0), so
the geometry is the MJCF's.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import mujoco
import numpy as np

from twin.core.errors import ConfigError
from twin.core.jit import njit


class BoomGeometry(NamedTuple):
    """The linkage's constants, from the model (module doc)."""

    c: float           # |O - B| [m]
    d: float           # |R - O| [m]
    beta: float        # direction of O - B [rad]
    alpha: float       # angle of R off the boom's axis [rad]
    l_min: float       # pin to pin at x = 0 [m]
    branch: float      # sign of sin u over the working range
    o: tuple[float, float]
    b: tuple[float, float]

    @classmethod
    def of(cls, model: mujoco.MjModel) -> BoomGeometry:
        """Read the geometry of a model with joints boom, barrel, slide and sites boom_pivot,
        barrel_pivot, rod_pin (on the boom) and rod_end (on the rod)."""
        try:
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            o = data.site("boom_pivot").xpos[[0, 2]]
            b = data.site("barrel_pivot").xpos[[0, 2]]
            r = data.site("rod_pin").xpos[[0, 2]]
            end = data.site("rod_end").xpos[[0, 2]]
            boom_x = data.body("boom").xmat.reshape(3, 3)[[0, 2], 0]
        except KeyError as err:
            raise ConfigError(f"mechanism: the model has no {err}; a boom needs the sites "
                              "boom_pivot, barrel_pivot, rod_pin, rod_end") from None
        ob = o - b
        c = float(np.hypot(*ob))
        d = float(np.hypot(*(r - o)))
        beta = math.atan2(ob[1], ob[0])
        boom_angle = math.atan2(boom_x[1], boom_x[0])
        alpha = math.atan2(r[1] - o[1], r[0] - o[0]) - boom_angle
        l_min = float(np.hypot(*(end - b)))
        u0 = alpha - beta
        return cls(c=c, d=d, beta=beta, alpha=alpha, l_min=l_min,
                   branch=1.0 if math.sin(u0) >= 0.0 else -1.0,
                   o=(float(o[0]), float(o[1])), b=(float(b[0]), float(b[1])))

    def length(self, theta: float) -> float:
        """Pin-to-pin length L(theta) [m] (law of cosines)."""
        return self.derivatives(theta)[0]

    def derivatives(self, theta: float) -> tuple[float, float, float, float]:
        """(L, dL/dtheta, d2L/dtheta2, d3L/dtheta3) (module doc) at theta."""
        ln, l1, l2, l3 = _lengths(self.c, self.d, theta + self.alpha - self.beta)
        return float(ln), float(l1), float(l2), float(l3)

    def angle(self, length: float) -> float:
        """The boom angle theta [rad] at which the cylinder is ``length`` long."""
        cos_u = (length**2 - self.c**2 - self.d**2) / (2.0 * self.c * self.d)
        if not -1.0 <= cos_u <= 1.0:
            raise ConfigError(f"mechanism: a cylinder length of {length:g} m is out of the "
                              "linkage's reach")
        return self.branch * math.acos(cos_u) - self.alpha + self.beta

    def lever_arm(self, theta: float) -> float:
        """|dL/dtheta| [m]: the cylinder force's lever arm about O."""
        return float(abs(self.derivatives(theta)[1]))

    def barrel_angle(self, theta: float) -> float:
        """The barrel's angle [rad] (from +x, up positive) when the boom is at theta."""
        psi = theta + self.alpha
        rx = self.o[0] + self.d * math.cos(psi) - self.b[0]
        rz = self.o[1] + self.d * math.sin(psi) - self.b[1]
        return math.atan2(rz, rx)

    def pose(self, x: float) -> tuple[float, float, float]:
        """(boom, barrel, slide) joint positions for the slide at x, the loop closed."""
        theta = self.angle(self.l_min + x)
        return theta, self.barrel_angle(theta), x


def set_pose(model: mujoco.MjModel, data: mujoco.MjData, geometry: BoomGeometry, x: float
             ) -> None:
    """Write the closed-loop joint positions for slide position x into data.qpos."""
    theta, phi, x = geometry.pose(x)
    data.qpos[model.joint("boom").qposadr[0]] = theta
    data.qpos[model.joint("barrel").qposadr[0]] = phi
    data.qpos[model.joint("slide").qposadr[0]] = x


class BoomReference:
    """A boom-angle reference theta(t) [rad] (any reference signal with derivatives) seen as the
    cylinder reference x(t) = L(theta(t)) - L_min, with exact derivatives (chain rule)."""

    def __init__(self, angle: Any, geometry: BoomGeometry) -> None:
        self.angle_signal, self.geometry = angle, geometry

    def __call__(self, t: float) -> float:
        return self.derivatives(t)[0]

    def derivatives(self, t: float) -> tuple[float, float, float, float]:
        """(x, x', x'', x''') at t: :meth:`sample_derivatives` at that one time."""
        x, x1, x2, x3 = self.sample_derivatives(np.array([float(t)]))[0]
        return float(x), float(x1), float(x2), float(x3)

    def sample_derivatives(self, times: Any) -> Any:
        """(x, x', x'', x''') at every time (:func:`_chain_rule` on the angle signal's own
        ``sample_derivatives``)."""
        from twin.physics.signals import sample_derivatives
        g = self.geometry
        ang = sample_derivatives(self.angle_signal, np.asarray(times, dtype=float))
        return _chain_rule(g.c, g.d, g.alpha, g.beta, g.l_min, np.ascontiguousarray(ang), 4)

    def sample(self, times: Any) -> Any:
        """x(t) alone at every time (the angle signal's ``sample``, then the length)."""
        from twin.physics.signals import sample
        g = self.geometry
        ang = sample(self.angle_signal, np.asarray(times, dtype=float)).reshape(-1, 1)
        return _chain_rule(g.c, g.d, g.alpha, g.beta, g.l_min, ang, 1)[:, 0]


@njit
def _lengths(c: float, d: float, u: float) -> tuple[float, float, float, float]:
    """(L, L', L'', L''') of the module doc at u = theta + alpha - beta: L^2 = c^2 + d^2 +
    2 c d cos u, L' = -c d sin u / L, L'' = (-c d cos u - L'^2) / L,
    L''' = (c d sin u - 3 L' L'') / L."""
    cd = c * d
    cos_u, sin_u = math.cos(u), math.sin(u)
    ln = math.sqrt(c * c + d * d + 2.0 * cd * cos_u)
    l1 = -cd * sin_u / ln
    l2 = (-cd * cos_u - l1 * l1) / ln
    l3 = (cd * sin_u - 3.0 * l1 * l2) / ln
    return ln, l1, l2, l3


@njit
def _chain_rule(c: float, d: float, alpha: float, beta: float, l_min: float, ang: Any,
                n_out: int) -> Any:
    """The first ``n_out`` of (x, x', x'', x''') at every row of ``ang`` (theta and its first
    three derivatives; its first column alone when ``n_out = 1``), by the chain rule through
    :func:`_lengths`: x = L - L_min, x' = L' th', x'' = L'' th'^2 + L' th'',
    x''' = L''' th'^3 + 3 L'' th' th'' + L' th'''."""
    out = np.empty((ang.shape[0], n_out))
    for i in range(ang.shape[0]):
        ln, l1, l2, l3 = _lengths(c, d, ang[i, 0] + alpha - beta)
        out[i, 0] = ln - l_min
        if n_out > 1:
            th1, th2, th3 = ang[i, 1], ang[i, 2], ang[i, 3]
            out[i, 1] = l1 * th1
            out[i, 2] = l2 * th1 * th1 + l1 * th2
            out[i, 3] = l3 * (th1 * th1 * th1) + 3.0 * l2 * th1 * th2 + l1 * th3
    return out


def hang_payload(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Put the payload on the boom's hook site (positions from the last kinematics)."""
    adr = int(model.joint("payload").qposadr[0])
    data.qpos[adr:adr + 3] = data.site("hook").xpos
    data.qpos[adr + 3:adr + 7] = data.body("boom").xquat


def park_payload(model: mujoco.MjModel, data: mujoco.MjData, geometry: BoomGeometry,
                 pick_angle_deg: float) -> None:
    """Put the payload where it waits on its stand: under the hook with the boom at the pick
    angle (the slide position there, within the stroke); data's other joints are left at that
    pose, so set the boom's pose after this."""
    stroke = float(model.jnt_range[model.joint("slide").id][1])
    x_rest = geometry.length(math.radians(pick_angle_deg)) - geometry.l_min
    set_pose(model, data, geometry, min(max(x_rest, 0.0), stroke))
    mujoco.mj_kinematics(model, data)
    hang_payload(model, data)


class Boom:
    """The boom of model/boom.xml in a plant's MuJoCo model and data: its pose, its payload (on
    the hook or on its stand, switched by the welds ``payload_hook`` and ``payload_stand``), the
    scheduled pick-up and set-down, and the force that holds it at rest. Recognised by its named
    elements: the joints ``boom`` and ``barrel`` (a payload: the body ``payload``)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, mechanism: Any) -> None:
        self.model, self.data, self.mechanism = model, data, mechanism
        self.geometry = BoomGeometry.of(model)
        self.has_payload = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                 "payload")) >= 0

    @staticmethod
    def present(model: mujoco.MjModel) -> bool:
        return all(int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)) >= 0
                   for j in ("boom", "barrel"))

    def pose(self, x0: float) -> None:
        """The joints closed around the slide at x0, the payload on the hook (attached from the
        start) or on its stand at the pick angle; the welds' poses from there."""
        m, d, mech = self.model, self.data, self.mechanism
        attached = mech.attach_s == 0.0
        if self.has_payload:
            if attached:
                mujoco.mj_kinematics(m, d)
                hang_payload(m, d)
            else:
                park_payload(m, d, self.geometry, mech.pick_angle_deg)
        set_pose(m, d, self.geometry, x0)
        mujoco.mj_kinematics(m, d)
        if self.has_payload and attached:
            hang_payload(m, d)
            mujoco.mj_kinematics(m, d)
        if self.has_payload:
            self.set_weld("payload_hook", attached)
            self.set_weld("payload_stand", not attached)

    def set_weld(self, name: str, active: bool) -> None:
        """Switch a weld on at the bodies' relative pose of now (eq_data: body2 in body1's
        frame), or off."""
        m, d = self.model, self.data
        i = m.equality(name).id
        if active:
            b1, b2 = int(m.eq_obj1id[i]), int(m.eq_obj2id[i])
            q1_inv = np.zeros(4)
            mujoco.mju_negQuat(q1_inv, d.xquat[b1])
            rel_p = np.zeros(3)
            mujoco.mju_rotVecQuat(rel_p, d.xpos[b2] - d.xpos[b1], q1_inv)
            rel_q = np.zeros(4)
            mujoco.mju_mulQuat(rel_q, q1_inv, d.xquat[b2])
            m.eq_data[i, 3:6] = rel_p
            m.eq_data[i, 6:10] = rel_q
        d.eq_active[i] = active

    def events(self) -> list[tuple[float, str]]:
        """The scheduled events: (time [s], "attach" | "release")."""
        mech = self.mechanism
        if not self.has_payload:
            return []
        out = []
        if mech.attach_s > 0.0:
            out.append((mech.attach_s, "attach"))
        if mech.release_s > 0.0:
            out.append((mech.release_s, "release"))
        return out

    def event(self, kind: str) -> None:
        """Carry out a scheduled event now: hook the payload to the boom, or set it down."""
        mujoco.mj_kinematics(self.model, self.data)
        self.set_weld("payload_hook", kind == "attach")
        self.set_weld("payload_stand", kind != "attach")

    def holding_force_N(self, x0: float, load: float = 0.0) -> float:
        """The hydraulic force [N] that holds the boom at rest at x0 under ``load``: virtual
        work, F = dU/dx + load, U the potential energy of every body in gravity from MuJoCo's
        kinematics, the loop closed at x +- h (central difference, h = 1e-5 m)."""
        m, d = self.model, self.data
        qpos = d.qpos.copy()
        h = 1e-5
        u = []
        hooked = self.has_payload and bool(d.eq_active[m.equality("payload_hook").id])
        for x in (x0 - h, x0 + h):
            set_pose(m, d, self.geometry, x)
            mujoco.mj_kinematics(m, d)
            if hooked:                          # the payload moves with the boom
                hang_payload(m, d)
                mujoco.mj_kinematics(m, d)
            u.append(-float(np.sum(m.body_mass[:, None] * d.xipos * m.opt.gravity)))
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        return (u[1] - u[0]) / (2.0 * h) + load
