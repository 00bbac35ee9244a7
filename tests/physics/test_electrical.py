"""The servo motor's electrical side and winding temperature (twin/physics/electrical.py, issue
31): the losses and the temperature against their closed forms, the energy balance extended,
and the paper's loaded cases flagged as the thermal overload they are."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin import scenario
from twin.core.errors import ConfigError
from twin.physics.electrical import DRIVE_KEYS, Electrical, drive_metrics
from twin.scenario import assembly

EL = Electrical()


def _steps(torque_Nm: float, speed_rev_per_s: float, n: int) -> np.ndarray:
    return np.column_stack([np.full(n, torque_Nm), np.full(n, speed_rev_per_s)])


def test_constant_duty_against_the_closed_forms() -> None:
    """Constant T and n for 100 s: copper R (T/k_t)^2 t, iron (c_h w + c_e w^2) t, inverter
    P_m (1/eta - 1) t; the winding at theta_amb + R_th P (1 - exp(-t/tau)), the exact solution
    the exact discretisation reproduces to round-off."""
    dt, n, torque, speed = 1e-3, 100_000, 6.0, 30.0
    m = drive_metrics(_steps(torque, speed, n), 0, 1, dt, EL, 4.5, shaft_input_J=None)
    t, w = n * dt, 2.0 * math.pi * speed
    p_cu = EL.winding_resistance_ohm * (torque / EL.torque_constant_Nm_per_A) ** 2
    p_fe = EL.iron_loss_W_per_rad_s * w + EL.iron_loss_W_per_rad2_s2 * w * w
    p_m = torque * w + p_cu + p_fe
    # summed over 1e5 steps: round-off 2.4e-12 measured
    assert m["energy_copper_J"] == pytest.approx(p_cu * t, rel=1e-11)
    assert m["energy_iron_J"] == pytest.approx(p_fe * t, rel=1e-11)
    assert m["energy_inverter_J"] == pytest.approx(p_m * (1.0 / 0.97 - 1.0) * t, rel=1e-11)
    theta = EL.ambient_temperature_C + EL.thermal_resistance_K_per_W * (p_cu + p_fe) * (
        1.0 - math.exp(-t / EL.thermal_time_constant_s))
    assert m["winding_temperature_max_C"] == pytest.approx(theta, rel=1e-11)
    assert m["rms_torque_over_rated"] == pytest.approx(6.0 / 4.5, rel=1e-12)
    assert m["motor_overloaded"] == 1.0                     # RMS above rated
    assert set(m) == set(DRIVE_KEYS) - {"energy_electrical_J"}


def test_rated_torque_at_rated_speed_runs_just_inside_the_limit() -> None:
    m = drive_metrics(_steps(4.5, 2500.0 / 60.0, 1000), 0, 1, 1e-3, EL, 4.5, 0.0)
    assert 150.0 < m["winding_temperature_steady_C"] < EL.winding_limit_C   # 153.6
    assert m["motor_overloaded"] == 0.0
    hot = drive_metrics(_steps(4.5, 2500.0 / 60.0, 1000), 0, 1, 1e-3,
                        Electrical(thermal_resistance_K_per_W=3.4), 4.5, 0.0)
    assert hot["motor_overloaded"] == 1.0                   # 158.9 degC: over the limit


def test_generating_returns_power_less_the_inverter_and_regeneration() -> None:
    """Braking (T w < 0, beyond the losses): the DC link gets P_m eta_inv eta_regen back; the
    rest is the inverter's line, >= 0, and eta_regen = 1 with eta_inv = 1 loses nothing."""
    torque, speed, n, dt = -5.0, 20.0, 1000, 1e-3
    el = Electrical(inverter_efficiency=0.9, regeneration_efficiency=0.5)
    m = drive_metrics(_steps(torque, speed, n), 0, 1, dt, el, 4.5, None)
    w = 2.0 * math.pi * speed
    p_m = torque * w + el.winding_resistance_ohm * 25.0 + (el.iron_loss_W_per_rad_s * w
                                                           + el.iron_loss_W_per_rad2_s2 * w * w)
    assert p_m < 0.0
    assert m["energy_inverter_J"] == pytest.approx(p_m * (0.45 - 1.0) * n * dt, rel=1e-12)
    ideal = drive_metrics(_steps(torque, speed, n), 0, 1, dt,
                          Electrical(inverter_efficiency=1.0), 4.5, None)
    assert ideal["energy_inverter_J"] == 0.0


def test_the_extended_balance_on_a_run() -> None:
    """The electrical input is the mechanical balance's shaft input plus the three losses (so
    it closes as that balance does, 1e-12); a lossless motor and inverter draw the shaft input
    itself; the paper's loaded case under pi-ad overloads the 4.5 N*m motor (RMS torque 1.94x
    rated measured, copper 76 W mean: the issue's 1.6-2.0x), the unloaded case does not."""
    loaded = scenario.load("simple-sine-f1", ["duration_s=5.0"], controller="pi-ad")
    _, m = assembly.execute(loaded)
    total = m["energy_input_J"] + m["energy_copper_J"] + m["energy_iron_J"] + \
        m["energy_inverter_J"]
    assert m["energy_electrical_J"] == pytest.approx(total, rel=1e-12)
    assert m["energy_closure_relative"] < 1e-9
    assert 1.6 < m["rms_torque_over_rated"] < 2.0 and m["motor_overloaded"] == 1.0
    assert 60.0 < m["copper_loss_mean_W"] < 90.0
    lossless = scenario.with_changes(loaded, {
        "plant.electrical.winding_resistance_ohm": 0.0, "plant.electrical.inverter_efficiency":
        1.0, "plant.electrical.iron_loss_W_per_rad_s": 0.0,
        "plant.electrical.iron_loss_W_per_rad2_s2": 0.0})
    _, m0 = assembly.execute(lossless)
    assert m0["energy_electrical_J"] == m0["energy_input_J"] == m["energy_input_J"]
    assert m0["rms_torque_Nm"] == m["rms_torque_Nm"]        # nothing feeds back
    free = scenario.load("simple-sine", ["duration_s=5.0"], controller="pi-ad")
    _, mf = assembly.execute(free)
    assert mf["motor_overloaded"] == 0.0 and mf["rms_torque_over_rated"] < 0.5


def test_bad_electrical_keys_are_one_line() -> None:
    with pytest.raises(ConfigError, match=r"^plant\.electrical\.inverter_efficiency: got 1\.2"):
        scenario.load("simple-sine", ["plant.electrical.inverter_efficiency=1.2"])
    with pytest.raises(ConfigError, match=r"^plant\.electrical\.torque_constant_Nm_per_A: "):
        scenario.load("simple-sine", ["plant.electrical.torque_constant_Nm_per_A=0"])
