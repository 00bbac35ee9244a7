"""The boom (model/boom.xml, twin/physics/boom.py): the linkage against the law of cosines, the
holding pressure against the analytic torque balance, the oscillation on the hydraulic spring
against the effective-mass formula, the closed loop's gap, and the scenarios."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
import pytest
from conftest import upward_crossing_period

from twin import scenario
from twin.control.open_loop import OpenLoop
from twin.physics.boom import BoomGeometry, set_pose
from twin.physics.params import PlantParams
from twin.physics.physics_model import model_path
from twin.physics.plant import Plant
from twin.physics.signals import Constant
from twin.scenario import assembly
from twin.simulation.runner import simulate

P = PlantParams()
BOOM = replace(P, mechanism=replace(P.mechanism, model="boom"))
G = 9.81
# model/boom.xml's numbers, written out independently of the code under test
PIVOT_O, B, D_PIN, L_MIN = np.array([0.0, 1.0]), np.array([0.2, 0.4]), 0.6, 0.62
M_BOOM, COM_BOOM, I_BOOM_C = 40.0, 1.0, 13.35
M_PAY, HOOK, I_PAY_C = 100.0, np.array([2.0, -0.26]), 0.667
M_BARREL, COM_BARREL, I_BARREL_C = 6.0, 0.23, 0.11
M_ROD, COM_ROD0, I_ROD_C = 3.0, 0.32, 0.09          # the rod's COM at 0.02 + 0.3 + x


def _cosine_law(theta: float) -> float:
    """|R - B| with R = O + d (cos theta, sin theta): c^2 + d^2 - 2 c d cos(angle at O)."""
    c = float(np.hypot(*(PIVOT_O - B)))
    angle_at_o = math.atan2(*(B - PIVOT_O)[::-1]) - theta       # between O->B and O->R
    return math.sqrt(c * c + D_PIN**2 - 2.0 * c * D_PIN * math.cos(angle_at_o))


def _rot(theta: float, v: np.ndarray) -> np.ndarray:
    return np.array([math.cos(theta) * v[0] - math.sin(theta) * v[1],
                     math.sin(theta) * v[0] + math.cos(theta) * v[1]])


def test_cylinder_length_follows_the_law_of_cosines() -> None:
    """Over the working range: MuJoCo's pin-to-pin distance with the pose of twin/physics/boom.py
    equals the law of cosines to 4e-15 m (measured 3.5e-16; the issue asks 1e-9 m), the loop closes
    (gap < 4e-15 m) and the inverse gives the angle back."""
    m = mujoco.MjModel.from_xml_path(str(model_path("boom.xml")))
    d = mujoco.MjData(m)
    g = BoomGeometry.of(m)
    for x in np.linspace(0.0, 0.4, 21):
        set_pose(m, d, g, float(x))
        mujoco.mj_kinematics(m, d)
        theta = float(d.qpos[m.joint("boom").qposadr[0]])
        pins = np.linalg.norm(d.site("rod_end").xpos - d.site("barrel_pivot").xpos)
        assert pins == pytest.approx(_cosine_law(theta), abs=4e-15)
        assert pins == pytest.approx(L_MIN + x, abs=4e-15)
        assert np.linalg.norm(d.site("rod_end").xpos - d.site("rod_pin").xpos) < 4e-15
        assert g.angle(g.length(theta)) == pytest.approx(theta, abs=1e-12)
    # the derivatives against central differences
    for theta in (-0.1, 0.2, 0.5):
        h = 1e-4
        ln, l1, l2, l3 = g.derivatives(theta)
        f = [g.length(theta + k * h) for k in (-2, -1, 0, 1, 2)]
        assert l1 == pytest.approx((f[3] - f[1]) / (2 * h), rel=1e-6)
        assert l2 == pytest.approx((f[3] - 2 * f[2] + f[1]) / h**2, rel=1e-5)
        h3 = 2e-3                      # (a larger step: the third difference loses digits)
        f = [g.length(theta + k * h3) for k in (-2, -1, 0, 1, 2)]
        assert l3 == pytest.approx((f[4] - 2 * f[3] + 2 * f[1] - f[0]) / (2 * h3**3), rel=1e-3)


def test_boom_reference_rows_are_the_chain_rule_at_every_time() -> None:
    """The boom-angle reference as the cylinder's (twin/physics/boom.py, compiled): x(t) is
    this file's own law of cosines at the angle theta(t), less L_min, to 7e-16 m over 2000 times
    (measured 2.2e-16), ``sample`` is exactly the rows' first column, and the three
    derivatives match central differences of x(t) (rel 2.5e-7, 2.3e-6 and 3e-5; measured at
    most 8.3e-8, 7.6e-7 and 1.0e-5, the differences' own truncation)."""
    ref = scenario.load("boom-lift").reference.build()
    times = np.linspace(0.0, 20.0, 2000)
    rows = ref.sample_derivatives(times)
    by_cosines = [_cosine_law(ref.angle_signal(float(t))) - L_MIN for t in times]
    assert np.max(np.abs(rows[:, 0] - by_cosines)) < 7e-16
    assert np.array_equal(ref.sample(times), rows[:, 0])
    for t in (1.3, 4.1, 7.7):
        h = 1e-3
        f = [ref(t + k * h) for k in (-2, -1, 0, 1, 2)]
        x1, x2, x3 = ref.derivatives(t)[1:]
        assert x1 == pytest.approx((f[3] - f[1]) / (2 * h), rel=2.5e-7)
        assert x2 == pytest.approx((f[3] - 2 * f[2] + f[1]) / h**2, rel=2.3e-6)
        assert x3 == pytest.approx((f[4] - 2 * f[3] + 2 * f[1] - f[0]) / (2 * h**3), rel=3e-5)


def _analytic(theta: float, x: float) -> tuple[float, float]:
    """(holding force [N], inertia seen at the cylinder [kg]) from the torque balance and the
    kinetic energy of the four bodies, by virtual work: F dL = sum m g dz."""
    g = BoomGeometry.of(mujoco.MjModel.from_xml_path(str(model_path("boom.xml"))))
    ln, l1, _, _ = g.derivatives(theta)
    r = PIVOT_O + D_PIN * np.array([math.cos(theta), math.sin(theta)])
    rb = r - B
    phi = math.atan2(rb[1], rb[0])
    dr = D_PIN * np.array([-math.sin(theta), math.cos(theta)])      # dR/dtheta
    dphi = (rb[0] * dr[1] - rb[1] * dr[0]) / (ln * ln)
    # weight moments about O of boom and payload, barrel about B, rod along the barrel
    moment = (M_BOOM * G * COM_BOOM * math.cos(theta)
              + M_PAY * G * _rot(theta, HOOK)[0])
    s_rod = COM_ROD0 + x
    dz_barrel = COM_BARREL * math.cos(phi) * dphi
    dz_rod = l1 * math.sin(phi) + s_rod * math.cos(phi) * dphi
    force = (moment + M_BARREL * G * dz_barrel + M_ROD * G * dz_rod) / l1
    inertia = (I_BOOM_C + M_BOOM * COM_BOOM**2 + I_PAY_C + M_PAY * float(HOOK @ HOOK)
               + (I_BARREL_C + M_BARREL * COM_BARREL**2) * dphi**2
               + M_ROD * (l1**2 + s_rod**2 * dphi**2) + I_ROD_C * dphi**2)
    return force, inertia / l1**2


@pytest.mark.parametrize("x", [0.02, 0.1, 0.2, 0.3, 0.38])
def test_holding_pressure_against_the_torque_balance(x: float) -> None:
    """The pressures the plant starts with hold the boom: p_A A_A - p_B A_B against the analytic
    torque balance within 8e-10 (measured 7.3e-11; the issue asks 0.5 %), and locked pumps keep
    it within 0.25 um of its place for 0.2 s (measured 0.024 um)."""
    plant = Plant(BOOM, "paper")
    plant.reset(x0=x)
    p_a, p_b, _ = plant.pressures
    held = p_a * P.cylinder.area_a_m2 - p_b * P.cylinder.area_b_m2
    theta = plant.geometry.angle(L_MIN + x)  # type: ignore[union-attr]
    assert held == pytest.approx(_analytic(theta, x)[0], rel=8e-10)
    r = simulate(plant, OpenLoop(Constant(0.0)), Constant(0.0), 0.2, x0=x)
    assert np.max(np.abs(r["x"] - x)) < 2.5e-7
    assert r["constraint_gap"].max() < 1e-6


@pytest.mark.parametrize("x", [0.1, 0.3])
def test_oscillation_on_the_hydraulic_spring(x: float) -> None:
    """Locked pumps, 3 bar more in A than holds the boom: it oscillates at
    sqrt(K / M_eff) / 2 pi, K = beta (A_A^2/V_A + A_B^2/V_B), M_eff = J / L'^2 (all four bodies),
    within 3e-3 (measured 1.2e-4 and 5e-6; the issue asks 2 %)."""
    plant = Plant(BOOM, "paper")
    plant.reset(x0=x)
    p_a, p_b, _ = plant.pressures
    r = simulate(plant, OpenLoop(Constant(0.0)), Constant(0.0), 0.5, x0=x, p_a0=p_a + 3e5,
                 p_b0=p_b)
    cyl, beta = P.cylinder, P.fluid.bulk_modulus_Pa
    k = beta * (cyl.area_a_m2**2 / cyl.volume_a_m3(x) + cyl.area_b_m2**2 / cyl.volume_b_m3(x))
    theta = plant.geometry.angle(L_MIN + x)  # type: ignore[union-attr]
    f_want = math.sqrt(k / _analytic(theta, x)[1]) / (2.0 * math.pi)
    f_got = 1.0 / upward_crossing_period(r.t, r["x"])
    assert f_got == pytest.approx(f_want, rel=3e-3)
    assert r["constraint_gap"].max() < 1e-6


@pytest.mark.parametrize("name", ["boom-lift", "boom-pick"])
def test_boom_scenarios_track_and_keep_the_loop_closed(name: str) -> None:
    """ABSMC on boom-lift and p-ff on boom-pick (ABSMC diverges at the payload's release,
    docs/model.md): they track, and the closed loop's gap stays below 1e-6 m."""
    kind = "absmc" if name == "boom-lift" else "p-ff"
    scn = scenario.with_changes(scenario.load(name), {"controller.kind": kind,
                                                      "record_every": 10})
    r, m = assembly.execute(scn)
    assert r["constraint_gap"].max() < 1e-6
    assert np.max(np.abs(r["force_end_stop"])) < 1e-6     # within the stroke: no stop force
    # measured: ABSMC 1.06 um RMS on boom-lift, p-ff 1.82 mm on boom-pick
    assert m["rms_error_m"] < (5e-6 if kind == "absmc" else 4e-3)
    if name == "boom-pick":                     # the payload came and went: the load stepped
        f = r["force_hydraulic"]
        t = r.t
        assert np.mean(f[(t > 12.0) & (t < 13.0)]) > np.mean(f[(t > 7.0) & (t < 8.0)]) + 1e3


def test_boom_recording_moves_the_boom_and_the_payload(tmp_path) -> None:
    """The recording of boom-pick draws the mechanism: the boom turns (its transform changes),
    the payload waits on its stand, rides the hook between attach_s and release_s, and stays
    where it was set down."""
    from conftest import read_component

    from twin import record
    scn = scenario.with_changes(scenario.load("boom-pick"), {"controller.kind": "p-ff",
                                                             "record_every": 10})
    r, _ = assembly.execute(scn)
    path = record.write_scenario_run(tmp_path / "b.rrd", r, scn, scene_hz=20.0)
    t, quat = read_component(path, "world/boom", "Transform3D:quaternion")
    assert np.ptp(quat.reshape(len(t), -1)[:, 1]) > 0.1          # the boom turns
    t, pos = read_component(path, "world/payload", "Transform3D:translation")
    pos = pos.reshape(len(t), 3)
    waiting, riding, down = pos[t < 9.9], pos[(t > 12.0) & (t < 18.0)], pos[t > 20.5]
    assert np.ptp(waiting, axis=0).max() < 1e-12
    assert np.ptp(riding[:, 2]) > 0.3                              # lifted with the boom
    assert np.ptp(down, axis=0).max() < 1e-12


def test_pi_ad_redesigned_for_the_boom_tracks_it() -> None:
    """PI-AD designed by its own procedure (twin.control.design.design_piad) for the boom's
    nominal plant (2200 kg): it tracks boom-pick through the pick-up and the release (measured
    11.4 um RMS, 0.275 mm max after 1 s), where the 100 kg design swings and ABSMC diverges."""
    from twin.control.design import design_piad
    scn = scenario.load("boom-pick", controller="pi-ad")
    gains = design_piad(scn.nominal_plant)
    scn = scenario.with_changes(scn, {**{f"controller.{k}": v for k, v in gains.items()},
                                      "record_every": 10})
    _, m = assembly.execute(scn)
    assert m["rms_error_m"] < 2e-5
    assert m["max_abs_error_after_settle_m"] < 5e-4


@pytest.mark.parametrize("changes", [
    {"controller.kind": "absmc"},
    {"controller.kind": "pi-ad", "sensing.preset": "realistic"},
    {"controller.kind": "pid", "fidelity": "full", "plant.cylinder.coulomb_friction_N": 200.0,
     "plant.cylinder.breakaway_friction_N": 300.0},
])
def test_the_step_reuses_the_forward_pass_of_its_acceleration_bit_for_bit(
        changes: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    """A mechanism's x'' comes from MuJoCo's forward pass at the control instant; the step then
    runs only mj_step's check and integrator (issue 32): every channel of every step is the
    same as with mj_step run whole (twin.physics.plant.REUSE_FORWARD off), with every step a
    control instant, at 2 kHz with realistic sensing, and with seal friction; the pick's
    events included."""
    from twin.physics import plant as plant_module
    runs = []
    for reuse in (True, False):
        monkeypatch.setattr(plant_module, "REUSE_FORWARD", reuse)
        scn = scenario.with_changes(scenario.load("boom-pick"), {
            "duration_s": 10.3, "record_every": 1, **changes})   # the pick at 10 s
        runs.append(assembly.execute(scn, keep_steps=True)[0])
    assert np.array_equal(runs[0].data, runs[1].data, equal_nan=True)
    assert np.array_equal(runs[0].steps, runs[1].steps, equal_nan=True)
    assert runs[0].meta["events"]
