"""One home for every fact: a new controller is one config + one registry line, and shows up in
scenarios, typed changes, ``paper`` runs and recordings; typed changes are validated."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import pytest

from twin import record, scenario
from twin.control import CONTROLLERS
from twin.control.base import Channel, Controller, ControllerConfig, command_channel
from twin.core.config import num
from twin.core.errors import ConfigError
from twin.experiments import paper
from twin.physics.params import PlantParams
from twin.scenario import assembly


@dataclass(frozen=True, kw_only=True)
class HoldConfig(ControllerConfig):
    """A user's controller: a P loop on position, its gain with a unit and a range."""

    kind = "hold"
    kp: float = num(100.0, "rev/s per m", "position gain", 0.0, math.inf)

    def build(self, nominal: PlantParams) -> Hold:
        return Hold(self)


class Hold(Controller):
    name = "hold"
    channels = (Channel("hold_error", "m", "hold", "error"), command_channel())

    def __init__(self, config: HoldConfig) -> None:
        self.kp = config.kp

    def reset(self, plant: object, period_s: float) -> None:
        self.internals = (0.0, 0.0)

    def update(self, t, y, ref):
        e = ref[0] - y[0]
        u = self.kp * e
        self.internals = (e, u)
        return u


@pytest.fixture
def registered(monkeypatch):
    monkeypatch.setitem(CONTROLLERS, "hold", HoldConfig)


def test_a_new_controller_runs_from_a_scenario_and_is_recorded(registered, tmp_path) -> None:
    scn = scenario.load("simple-sine", ["controller.kind=\"hold\"", "controller.kp=50.0",
                                        "duration_s=0.5"])
    assert isinstance(scn.controller, HoldConfig) and scn.controller.kp == 50.0
    result, metrics = assembly.execute(scn)
    assert metrics["rms_error_m"] > 0.0
    assert record.series_for(result)["controller/hold"][0] == ("error", "hold_error", 1e3)
    assert record.controller_panels(result)["controller/hold"][0] == "hold: error [mm]"
    with pytest.raises(ConfigError, match=r"^controller\.kp: got -1"):
        scenario.load("simple-sine", ["controller.kind=\"hold\"", "controller.kp=-1.0"])


def test_a_new_controller_runs_in_the_paper_cases(registered) -> None:
    m = paper.run_case("simple-sine", "hold", "paper", {"duration_s": 0.3})
    assert m["status"] == "ok" and m["duration_s"] == pytest.approx(0.3)


def test_typed_changes_are_validated_and_name_the_key() -> None:
    scn = scenario.load("simple-sine-f1")
    projected = scenario.with_changes(scn, {"controller.projection": True})
    assert projected == scenario.load("simple-sine-f1", ["controller.projection=true"])
    from twin.control.absmc import LAYOUT
    built = assembly.build_controller(projected)
    assert built._p[LAYOUT.p.projection] == 1.0          # the law projects
    assert assembly.build_controller(scn)._p[LAYOUT.p.projection] == 0.0
    for changes, key in (({"controller.k1": 0.0}, "controller.k1"),
                         ({"controller.colour": 1.0}, "controller.colour"),
                         ({"controller.kind": "lqr"}, "controller.kind"),
                         ({"sensing.delay_samples": -1}, "sensing.delay_samples"),
                         ({"plant.cylinder.mass_kg": 0.0}, "plant.cylinder.mass_kg"),
                         ({"load.kind": "step"}, "load.after_N"),
                         ({"reference.kind": "none"}, "reference.kind"),
                         ({"controller.period_s": 1.5e-4}, "controller.period_s"),
                         ({"duration": 1.0}, "duration")):
        with pytest.raises(ConfigError) as info:
            scenario.with_changes(scn, changes)
        msg = str(info.value)
        assert msg.startswith(key) and "\n" not in msg, (changes, msg)


def test_changing_the_kind_keeps_the_period_and_takes_defaults() -> None:
    scn = scenario.with_changes(scenario.load("simple-sine-f1"), {"controller.period_s": 2e-4})
    pid = scenario.with_changes(scn, {"controller.kind": "pid"})
    assert pid.controller.kind == "pid" and pid.controller.period_s == 2e-4
    resolved = pid.controller.resolve(pid.nominal_plant)
    assert resolved.kp is not None and resolved.limit_rpm == pid.nominal_plant.motor.speed_limit_rpm


def test_a_plant_change_is_checked_against_the_scenarios_own_plant() -> None:
    """A rod of 70 mm is fine in a 100 mm bore: the check uses the scenario's cylinder, not the
    default 60 mm one."""
    scn = scenario.with_changes(scenario.load("simple-sine"), {"plant.cylinder.bore_m": 0.1})
    wide = scenario.with_changes(scn, {"plant.cylinder.rod_m": 0.07})
    assert wide.nominal_plant.cylinder.rod_m == 0.07 and wide.nominal_plant.cylinder.bore_m == 0.1
    with pytest.raises(ConfigError, match=r"^plant\.cylinder\.rod_m"):
        scenario.with_changes(scn, {"plant.cylinder.rod_m": 0.12})


def test_a_compiled_law_declares_its_arrays_once() -> None:
    """The parameter array is built by name from the layout: a missing or unknown name is an
    error, the period goes to ``dt`` by name, and a layout whose internals are not the channels
    is refused."""
    from twin.control.pid import LAYOUT, PID, PIDConfig
    with pytest.raises(ValueError, match=r"missing \['n_max'\], unknown \['limit'\]"):
        LAYOUT.params(kp=1.0, ki=0.0, kd=0.0, tf=1.0, dt=0.0, limit=1.0)
    ctl = PID(PIDConfig().resolve(PlantParams()))
    ctl.reset(None, 3e-4)
    assert ctl._p[LAYOUT.p.dt] == 3e-4 and LAYOUT.param_names[LAYOUT.p.dt] == "dt"
    assert ctl._p[LAYOUT.p.kp] == PIDConfig().resolve(PlantParams()).kp

    class Wrong(PID):
        channels = PID.channels[:-1]
    with pytest.raises(ValueError, match="internals are not its channels"):
        Wrong(PIDConfig().resolve(PlantParams()))


def test_every_tracking_controller_declares_what_may_be_tuned() -> None:
    """Each shipped tracking controller names its tunable gains with a range that holds its
    shipped (paper or committed) value; open loop has none and needs no reference."""
    for kind, cfg in CONTROLLERS.items():
        tun = cfg.tunables()
        if not cfg.needs_reference:
            assert tun == {}, kind
            continue
        assert tun, kind
        resolved = cfg().resolve(PlantParams())
        for key, t in tun.items():
            value = getattr(resolved, "lam" if key == "lambda" else key)
            for v in (value if isinstance(value, tuple) else (value,)):
                assert v == 0.0 or t.lo <= v <= t.hi, (kind, key, v, t)
    assert set(CONTROLLERS["pi-ad"].tunables()) == {"kp", "ki", "kpl", "tau_hp_s"}
    assert set(CONTROLLERS["absmc"].tunables()) == {"k1", "k2", "c1", "c2", "h1", "h2",
                                                    "lambda", "sigma_per_s", "boundary_layer"}
    assert set(CONTROLLERS["adrc"].tunables()) == {"bandwidth_Hz", "observer_ratio"}
    for kind, cfg in CONTROLLERS.items():     # structural options are fields, never searched
        names = {f.name for f in dataclasses.fields(cfg)}
        assert set(cfg.structural) <= names, kind
        assert not set(cfg.structural) & set(cfg.tunables()), kind
    assert "projection" in CONTROLLERS["absmc"].structural


def test_a_controller_written_for_the_old_name_is_told_the_new_one() -> None:
    """A user's controller that still sets ``signals`` (the name before 'internals') gets one
    line naming the rename, not a silent zero row or a broadcast error."""
    class Old(Hold):
        def reset(self, plant: object, period_s: float) -> None:
            self.signals = (0.0, 0.0)
    with pytest.raises(ConfigError, match="'signals' is now called 'internals'"):
        Old(HoldConfig()).reset(None, 1e-4)
