"""Assembly: a validated :class:`twin.scenario.Scenario` becomes what a run needs -- a plant, a
controller, a sensor, the reference and the load, the start state in SI (:func:`build`) -- and
runs (:func:`execute`). The scenario file format is twin/scenario/format.py. This is the one
build path: ``run``, ``paper``, sweeps and tuning (through :func:`execute`), the Gymnasium
environments, the FMU, a replay and a calibration of a rig's log, and the loop analysis all
build their parts here, so a scenario's sensing, start pressures and plant mean the same
everywhere."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from twin.control.base import Controller
from twin.core.errors import ConfigError, DivergenceError
from twin.scenario import Scenario


@dataclass
class Build:
    """What a run of a scenario needs, built once (:func:`build`)."""

    scenario: Scenario
    plant: Any                       # twin.physics.plant.Plant, of the perturbed plant
    controller: Controller | None    # set up with the nominal plant; None when not asked for
    sensor: Any                      # twin.physics.sensing.Sensor, or None for ideal sensing
    reference: Any                   # the time signal y_d(t) (None when the scenario has none)
    load: Any                        # the load force F(t) [N]


def build(scn: Scenario, *, controller: bool = True, plant: Any = None) -> Build:
    """The scenario's parts (:class:`Build`); ``plant``: reuse this plant (an environment that
    resets the same machine), else a new one of the scenario's perturbed plant."""
    from twin.physics.plant import Plant
    return Build(scenario=scn,
                 plant=plant if plant is not None else Plant(scn.true_plant, None, scn.dt_s),
                 controller=build_controller(scn) if controller else None,
                 sensor=build_sensor(scn),
                 reference=scn.reference.build(),
                 load=scn.load.build())


def build_controller(scn: Scenario) -> Controller:
    """The scenario's controller (its tuned values where it asks for them), set up with the
    nominal plant (not the perturbed one)."""
    return scn.controller_config().build(scn.nominal_plant)


def build_sensor(scn: Scenario, seed: int | None = None) -> Any:
    """The scenario's sensor model (twin.physics.sensing), or None when the sensing is ideal;
    its noise seeded by ``seed`` (default: the scenario's)."""
    from twin.physics.sensing import Sensor
    sensor = Sensor(scn.sensing, scn.nominal_plant, scn.seed if seed is None else seed)
    return None if sensor.ideal else sensor


def execute(scn: Scenario, progress: Any = None, observer: Any = None, *,
            keep_steps: bool = False, rows_to: Any = None) -> tuple[Any, dict[str, float]]:
    """Build and run a scenario: (Result, metrics). DivergenceError propagates, with the eq. 31
    report in its partial result's meta as in a finished one. ``progress(steps_done,
    n_steps)``, ``observer``, ``keep_steps`` and ``rows_to`` are passed to the runner
    (twin.simulation.runner.simulate)."""
    from twin.control.base import velocity_feedforward_rev_per_m
    from twin.simulation.metrics import reference_activity, summarize
    from twin.simulation.runner import simulate

    b = build(scn)
    assert b.controller is not None
    report = b.controller.report
    try:
        result = simulate(b.plant, b.controller, b.load, scn.duration_s,
                          reference=b.reference, control_period_s=scn.controller_period_s,
                          record_every=scn.rows_every, sensor=b.sensor,
                          x0=scn.x0_m, p_a0=scn.p_a0_Pa, p_b0=scn.p_b0_Pa,
                          progress=progress, observer=observer, keep_steps=keep_steps,
                          rows_to=rows_to)
    except DivergenceError as err:
        if report is not None and err.partial is not None:
            err.partial.meta["stability"] = report.message()
        raise
    if report is not None:
        result.meta["stability"] = report.message()
    activity = reference_activity(b.reference, velocity_feedforward_rev_per_m(scn.nominal_plant),
                                  scn.duration_s, scn.controller_period_s or scn.dt_s)
    metrics = summarize(result, reference_activity_rev_per_s2=activity)
    b.plant.release()               # its MuJoCo model and data to the next run's plant
    return result, metrics


#: The one status vocabulary of a run in a batch (``paper``, ``tune``, sweeps): it finished
#: (ok), left the model's bounds (diverged, at ``diverged_at_s``), was not a valid scenario as
#: asked (refused: a ConfigError, its one line in ``message``), or hit a bug (error: kept so a
#: sweep goes on, only with ``catch_bugs``). A tuning's constraint on the share of time at a
#: drive limit is its own verdict (``at_limit``), not a status.
STATUSES = ("ok", "diverged", "refused", "error")


def run_case(make: Callable[[], Scenario], on_result: Callable[[Scenario, Any], None]
             | None = None, *, catch_bugs: bool = False) -> dict[str, Any]:
    """The one case runner: the scenario ``make()`` builds, executed, as a row of
    :data:`STATUSES` -- ``{"status", "diverged_at_s", "message", **metrics}`` (metrics only
    when ok). ``on_result(scn, result)`` sees the full result (a diverged run's partial one,
    ``meta["diverged_at_s"]`` and ``meta["diverged"]``, the error's line, set) before it is
    dropped; it never steers the outcome."""
    try:
        scn = make()
    except ConfigError as err:
        return {"status": "refused", "diverged_at_s": None, "message": str(err)}
    try:
        result, metrics = execute(scn)
    except DivergenceError as err:
        if on_result is not None and err.partial is not None:
            err.partial.meta["diverged_at_s"] = err.time_s
            err.partial.meta["diverged"] = str(err)
            on_result(scn, err.partial)
        return {"status": "diverged", "diverged_at_s": err.time_s, "message": str(err)}
    except ConfigError as err:
        return {"status": "refused", "diverged_at_s": None, "message": str(err)}
    except Exception as err:                # a bug must not stop a sweep: kept in its row
        if not catch_bugs:
            raise
        return {"status": "error", "diverged_at_s": None,
                "message": f"{type(err).__name__}: {err}"}
    if on_result is not None:
        on_result(scn, result)
    return {"status": "ok", "diverged_at_s": None, "message": "", **metrics}
