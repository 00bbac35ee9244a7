"""One path for every change (issue 20): ``--set``, a sweep's ``[set]``, grid axes, ``paper``
and code all go through the typed ``scenario.with_changes``; sensor presets have one home."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import run_cli

from twin import scenario
from twin.core.errors import ConfigError
from twin.core.files import parse_assignment
from twin.experiments import paper, sweep
from twin.physics.sensing import PRESETS, SensingParams


def test_set_and_with_changes_give_the_same_scenario(tmp_path: Path) -> None:
    """A kind change on a file that sets keys of the old kind, a datasheet-unit plant key, a
    perturbation and the period: the command line's way equals the typed one."""
    f = tmp_path / "s.toml"
    f.write_text('duration_s = 1.0\n[controller]\nkind = "absmc"\nk1 = 150.0\n[reference]\n'
                 'kind = "simple-sine"\n')
    pairs = [("controller.kind", "pid"), ("plant.cylinder.bore_mm", 70.0),
             ("perturb.cylinder.mass_kg", 2.0), ("controller.period_s", 2e-4)]
    typed = scenario.with_changes(scenario.load(f), dict(pairs))
    sets = [f"{k}={v!r}" if not isinstance(v, str) else f"{k}={v}" for k, v in pairs]
    assert scenario.load(f, sets) == typed
    assert typed.controller.kind == "pid" and typed.controller.period_s == 2e-4
    assert typed.nominal_plant.cylinder.bore_m == pytest.approx(0.070)
    assert typed.true_plant.cylinder.mass_kg == 200.0
    assert typed.nominal_plant.cylinder.mass_kg == 100.0


def test_a_kind_takes_the_keys_given_with_it(tmp_path: Path, monkeypatch) -> None:
    """reference.kind = table needs its file: given together they make one table."""
    (tmp_path / "r.csv").write_text("t_s,position_m\n0,0.1\n1,0.2\n2,0.25\n3,0.2\n4,0.1\n"
                                    "5,0.1\n")
    monkeypatch.chdir(tmp_path)
    scn = scenario.load("simple-sine", ["reference.kind=table", "reference.file=r.csv",
                                        "duration_s=1.0"])
    assert scn.reference.kind == "table"
    assert scn.reference.build()(0.0) == pytest.approx(0.1)
    speed = scenario.load("open-loop-step", ["controller.speed.kind=constant",
                                             "controller.speed.speed_rpm=60"])
    assert speed.controller.speed.speed_rpm == 60.0   # type: ignore[attr-defined]


def test_relations_are_checked_on_the_changed_scenario() -> None:
    """A file changed into validity runs; a change out of it names the key as written."""
    scn = scenario.load("simple-sine", ["plant.cylinder.stroke_m=0.25",
                                        "reference.kind=step", "reference.after_m=0.2",
                                        "reference.t0_s=1", "reference.rise_time_s=0.1"])
    assert scn.nominal_plant.cylinder.stroke_m == 0.25
    with pytest.raises(ConfigError, match=r"^reference: y_d = 0\.25 m at t = 3\.66"):
        scenario.load("simple-sine", ["plant.cylinder.stroke_m=0.25"])
    with pytest.raises(ConfigError, match=r"^controller\.k1: got 0"):
        scenario.load("simple-sine-f1", ["controller.k1=0"])


@pytest.mark.parametrize(("pair", "key", "values"), [
    # (a valid final pair whose first key alone breaks the relation with the default of the
    # second; the SI field it sets, the values)
    (("plant.cylinder.bore_mm=25", "plant.cylinder.rod_mm=10"), "cylinder",
     {"bore_m": 0.025, "rod_m": 0.010}),
    (("plant.thermal.viscosity_40C_mm2_per_s=5", "plant.thermal.viscosity_100C_mm2_per_s=2"),
     "thermal", {"viscosity_40C_mm2_per_s": 5.0, "viscosity_100C_mm2_per_s": 2.0}),
    (("plant.accumulator.initial_pressure_bar=3", "plant.accumulator.precharge_bar=2"),
     "accumulator", {"initial_pressure_Pa": 3e5, "precharge_Pa": 2e5}),
])
def test_relations_within_a_plant_section_do_not_depend_on_the_order_of_the_keys(
        pair: tuple[str, str], key: str, values: dict[str, float]) -> None:
    """Both orders of a valid pair give the same scenario (a relation of the section was
    checked after the first key, against the default of the second: bore 25 mm was refused
    with the default 30 mm rod even when the rod was set to 10 mm next); the first key alone
    is refused, named as written under plant."""
    a = scenario.load("simple-sine-f1", [*pair, "duration_s=1"])
    b = scenario.load("simple-sine-f1", [*pair[::-1], "duration_s=1"])
    assert a == b
    section = getattr(a.nominal_plant, key)
    for name, v in values.items():
        assert getattr(section, name) == pytest.approx(v, rel=1e-12)
    with pytest.raises(ConfigError, match=rf"^plant\.{key}\."):
        scenario.load("simple-sine-f1", [pair[0], "duration_s=1"])
    typed = scenario.with_changes(scenario.load("simple-sine-f1"),
                                  dict(parse_assignment(p) for p in pair[::-1]))
    assert getattr(typed.nominal_plant, key) == section

def test_relations_are_checked_whatever_other_threads_change() -> None:
    """The "checked once, after the changes" state is per thread: a sweep's threads changing
    their scenarios at the same time neither skip a check nor leave it off (it was one flag for
    the process, so a thread finishing could leave the checks off for every later scenario)."""
    import threading
    base = scenario.load("simple-sine")
    errors: list[str] = []

    def work() -> None:
        for i in range(150):
            scenario.with_changes(base, {"perturb.cylinder.mass_kg": 1.0 + i * 1e-3,
                                         "controller.k1": 100.0 + i})
            try:
                scenario.with_changes(base, {"plant.cylinder.stroke_m": 0.25})
                errors.append("a reference beyond the stroke was not refused")
            except ConfigError:
                pass

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with pytest.raises(ConfigError, match=r"^reference: y_d = 0\.25 m"):
        scenario.with_changes(base, {"plant.cylinder.stroke_m": 0.25})


def test_a_step_reference_outside_the_stroke_is_refused_wherever_it_leaves() -> None:
    """Checked at every physics step the run samples: a step placed between coarse samples
    near the end (0.4 ms before it) is caught too."""
    with pytest.raises(ConfigError, match=r"^reference: y_d = .* at t = 19\.99"):
        scenario.load("simple-sine", ["reference.kind=step", "reference.after_m=0.45",
                                      "reference.t0_s=19.9995", "reference.rise_time_s=1e-4"])


def test_sweep_set_takes_dotted_keys_quoted_or_not(tmp_path: Path) -> None:
    for key in ('controller.kind', '"controller.kind"'):
        f = tmp_path / "s.toml"
        f.write_text(f'base = "simple-sine-f1"\n[set]\n{key} = "pid"\nduration_s = 0.2\n'
                     '[grid]\n"seed" = [0, 1]\n')
        sw = sweep.load(f)
        assert sw.base.controller.kind == "pid" and sw.base.duration_s == 0.2
    f.write_text('base = "simple-sine-f1"\n[set]\ncontroller.k1 = 0.0\n[grid]\nseed = [0]\n')
    with pytest.raises(ConfigError, match=r"^set\.controller\.k1: got 0"):
        sweep.load(f)


def test_a_sweep_refuses_a_run_that_cannot_run_before_any_starts(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('base = "simple-sine"\n[set]\ncontroller.kind = "pid"\n'
                 '[grid]\nduration_s = [0.2, 0.20005]\n')
    out = tmp_path / "out.csv"
    r = run_cli("sweep", str(f), "--out", str(out))
    assert r.returncode == 2 and "duration_s: got 0.20005 s" in r.stderr, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_a_sweeps_set_and_its_axis_make_a_valid_pair_together(tmp_path: Path) -> None:
    """[set] bore 25 mm is below the default 30 mm rod on its own; with the axis's rods each run
    is valid, and is built (the relations are checked on each run's scenario, not on the base
    with [set] alone); an axis value that breaks the pair is refused naming its run."""
    f = tmp_path / "s.toml"
    f.write_text('base = "simple-sine-f1"\n[set]\n"plant.cylinder.bore_mm" = 25\n'
                 'duration_s = 0.2\n[grid]\n"plant.cylinder.rod_mm" = [10, 20]\n')
    sw = sweep.load(f)
    rods = [sw.scenario_of(run).nominal_plant.cylinder.rod_m for run in sw.runs]
    assert rods == pytest.approx([0.010, 0.020], rel=1e-12)
    bores = [sw.scenario_of(run).nominal_plant.cylinder.bore_m for run in sw.runs]
    assert bores == pytest.approx([0.025, 0.025], rel=1e-12)
    f.write_text(f.read_text().replace("[10, 20]", "[10, 28]"))
    with pytest.raises(ConfigError, match=r"^run 1 \(plant\.cylinder\.rod_mm = 28\): "
                                          r"plant\.cylinder\.rod_m: got 0\.028 m"):
        sweep.load(f)

def test_sensor_presets_have_one_home() -> None:
    """[sensing] preset, --sensing and paper's realistic sensing are the same table; fields
    given beside the preset override it; the preset sets the control period."""
    real = PRESETS["realistic"]
    by_key = scenario.with_changes(scenario.load("simple-sine-f1"),
                                   paper.SENSINGS["realistic"]).sensing
    by_flag = scenario.load("simple-sine-f1", sensing="realistic").sensing
    assert by_key == by_flag == SensingParams(**real, preset="realistic")
    assert scenario.load("simple-sine-f1", sensing="realistic").controller_period_s == 5e-4
    over = scenario.load("simple-sine-f1", ["sensing.delay_samples=3"], sensing="realistic")
    assert over.sensing.delay_samples == 3 and over.sensing.position_resolution_m == 1e-6
    with pytest.raises(ConfigError, match=r"^sensing\.preset: got 'lab'; allowed: ideal, "
                                          r"realistic$"):
        scenario.load("simple-sine-f1", ["sensing.preset=lab"])
    with pytest.raises(ConfigError, match=r"^sensing\.sample_period_s: got 0\.0005 s with "
                                          r"controller\.period_s 0\.0002 s"):
        scenario.load("simple-sine-f1", ["controller.period_s=2e-4"], sensing="realistic")


def test_a_preset_in_a_scenario_file(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('duration_s = 0.2\n[controller]\nkind = "pi-ad"\n[reference]\n'
                 'kind = "simple-sine"\n[sensing]\npreset = "realistic"\ndelay_samples = 2\n')
    scn = scenario.load(f)
    assert scn.sensing.estimator == "observer" and scn.sensing.delay_samples == 2
    r = run_cli("run", str(f))
    assert r.returncode == 0, r.stderr
    r = run_cli("run", "simple-sine", "--sensing", "lab")
    assert r.returncode == 2 and "--sensing" in r.stderr
