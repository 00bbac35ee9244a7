"""Plant issue, test 10: the MuJoCo-coupled twin against an independent stiff integration.

The same pure-function circuit (twin.physics.hydraulics.evaluate), the same drive
(twin.physics.motor.rates) and
Newton's law M x'' = p_A A_A - p_B A_B - B x' - k x - F, integrated by scipy's Radau (rtol 1e-9)
with no MuJoCo, must agree with the twin on a 2 s open-loop run with a speed step and a load step:
x within 0.0015 % of the stroke and each pressure within 0.2 % of its range (RMS); measured x
0.00047 %, p_A / p_B 0.013 / 0.009 % (paper) and 0.027 / 0.060 % (full). This checks the coupling
scheme of twin/physics/plant.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin.control.open_loop import OpenLoop
from twin.physics import hydraulics, motor
from twin.physics.params import PlantParams, with_fidelity
from twin.physics.plant import Plant
from twin.physics.signals import Step
from twin.simulation.runner import simulate

SPEED = Step(0.0, 10.0, 0.1, 0.02)        # 0 -> 10 rev/s at 0.1 s, 20 ms rise
LOAD = Step(0.0, 5000.0, 1.0, 0.02)       # 0 -> 5 kN at 1.0 s


def reference_solution(params: PlantParams, fidelity: str, x0: float, state0, t_eval):
    c = hydraulics.circuit(with_fidelity(params, fidelity))
    dr = motor.drive(with_fidelity(params, fidelity))
    cyl = params.cylinder

    def rhs(t, y):
        x, v, p_a, p_b, gas, n, z = y
        n_cmd = SPEED(t)
        p_acc = hydraulics.accumulator_pressure(c, gas)
        if dr.ideal:
            n, dn, dz = n_cmd, 0.0, 0.0
        else:
            dn, dz, _ = motor.rates(dr, n_cmd, n, z, hydraulics.pump_torque_Nm(c, p_a, p_b, p_acc))
        r = hydraulics.evaluate(c, x, v, p_a, p_b, p_acc, n)
        acc = (p_a * c.area_a - p_b * c.area_b - cyl.damping_N_s_per_m * v
               - cyl.spring_N_per_m * x - LOAD(t)) / cyl.mass_kg
        return [v, acc, r[0], r[1], r[2], dn, dz]

    p_a0, p_b0, gas0, n0, z0 = state0
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), [x0, 0.0, p_a0, p_b0, gas0, n0, z0], method="Radau",
                    t_eval=t_eval, rtol=1e-9, atol=[1e-10, 1e-9, 1e-2, 1e-2, 1e-14, 1e-8, 1e-8],
                    max_step=1e-3)
    assert sol.success, sol.message
    return sol.y


@pytest.mark.parametrize("fidelity", ["paper", "full"])
def test_twin_agrees_with_radau(fidelity: str) -> None:
    params = PlantParams()
    plant = Plant(params, fidelity)
    x0 = 0.1
    twin = simulate(plant, OpenLoop(SPEED), LOAD, 2.0, x0=x0, record_every=10)
    plant.reset(x0=x0, load0=LOAD(0.0))
    y = reference_solution(params, fidelity, x0, plant.circuit_state, twin.t)
    assert np.sqrt(np.mean((twin["x"] - y[0]) ** 2)) < 1.5e-5 * params.cylinder.stroke_m
    for name, row in (("p_a", 2), ("p_b", 3)):
        rms = np.sqrt(np.mean((twin[name] - y[row]) ** 2))
        assert rms < 2e-3 * np.ptp(y[row]), (name, rms, np.ptp(y[row]))
    assert np.ptp(y[0]) > 0.03               # it really moved (about 6 cm)
