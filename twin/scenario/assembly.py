"""Assembly: a validated :class:`twin.scenario.Scenario` becomes a plant, a controller, signals
and a sensor, and runs. The scenario file format is twin/scenario/format.py; this is the one place
that builds and executes a run (the CLI, ``ddh-twin paper`` and sweeps all come through here)."""

from __future__ import annotations

import math
from typing import Any

from twin.control.base import Controller
from twin.core.errors import DivergenceError
from twin.scenario import Scenario


def build_controller(scn: Scenario) -> Controller:
    """The scenario's controller (its tuned values where it asks for them), set up with the
    nominal plant (not the perturbed one)."""
    return scn.controller_config().build(scn.nominal)


def build_sensor(scn: Scenario) -> Any:
    """The scenario's sensor model (twin.physics.sensing), or None when the sensing is ideal."""
    from twin.physics.sensing import Sensor
    sensor = Sensor(scn.sensing, scn.nominal, scn.seed)
    return None if sensor.ideal else sensor


def execute(scn: Scenario, progress: Any = None, observer: Any = None
            ) -> tuple[Any, dict[str, float]]:
    """Build and run a scenario: (Result, metrics). DivergenceError propagates, with the eq. 31
    report in its partial result's meta as in a finished one. ``progress(steps_done,
    n_steps)`` is passed to the runner."""
    from twin.physics.plant import Plant
    from twin.simulation.metrics import summarize
    from twin.simulation.runner import simulate

    plant = Plant(scn.plant, scn.fidelity, scn.dt_s)
    reference = scn.reference.build()
    controller = build_controller(scn)
    report = controller.report
    try:
        result = simulate(plant, controller, scn.load.build(), scn.duration_s,
                          reference=reference, control_period_s=scn.controller_period_s,
                          record_every=scn.record_every, x0=scn.x0_m, sensor=build_sensor(scn),
                          p_a0=None if scn.p_a0_bar is None else scn.p_a0_bar * 1e5,
                          p_b0=None if scn.p_b0_bar is None else scn.p_b0_bar * 1e5,
                          progress=progress, observer=observer)
    except DivergenceError as err:
        if report is not None and err.partial is not None:
            err.partial.meta["stability"] = report.message()
        raise
    if report is not None:
        result.meta["stability"] = report.message()
    period = getattr(reference, "period_s", math.inf)
    metrics = summarize(result, rated_torque_Nm=scn.plant.motor.rated_torque_Nm,
                        reference_period_s=period)
    return result, metrics
