"""Visual-runs issue, tests 1-3 and 5: recordings read back, verified, diverged runs, bad paths."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
import rerun as rr
from conftest import read_component
from rerun.chunk import RrdReader

from twin import record, scenario
from twin.control.base import Channel, Controller
from twin.physics import hydraulics
from twin.physics.physics_model import model_path
from twin.scenario import assembly

RERUN_CLI = Path(sys.executable).parent / "rerun"


def entity_paths(path: Path) -> set[str]:
    return {str(ch.entity_path) for ch in RrdReader(str(path)).stream()}


@pytest.fixture(scope="module")
def run_and_recording(tmp_path_factory):
    scn = scenario.load("simple-sine-f1", ("fidelity=full", "duration_s=0.5"))
    result, _ = assembly.execute(scn)
    out = tmp_path_factory.mktemp("rec") / "run.rrd"
    rr.set_strict_mode(True)
    record.write(out, result, model=mujoco.MjModel.from_xml_path(str(model_path())),
                 metadata=record.scenario_metadata(scn), series_hz=1000.0, scene_hz=50.0,
                 stability=result.meta["stability"])
    return result, out


def test_every_series_is_present_and_equals_the_result(run_and_recording) -> None:
    """Each series entity holds the result's channel in display units at the 1 kHz samples
    (scalars are float64: equal to 1e-12 relative); a component's power is its mean power
    between those samples."""
    result, path = run_and_recording
    paths = entity_paths(path)
    stride = record.stride_for(result, 1000.0)
    assert stride == 1                           # a scenario's rows are at 1 kHz by default
    t_expected = result.t[::stride]
    series = record.series_for(result)
    for must in ("signals/position", "signals/error", "signals/pressure", "signals/motor/speed",
                 "signals/motor/torque", "signals/flows", "signals/load", "controller/s",
                 "controller/estimates/tau1_hat", "controller/estimates/a4_hat"):
        assert must in series
    for entity, items in series.items():
        assert "/" + entity in paths, entity
        t, v = read_component(path, entity)
        assert np.allclose(t, t_expected, atol=1e-9)
        v = v.reshape(len(t), -1)
        for j, (_, ch, factor) in enumerate(items):
            want = record.values(result, ch, slice(None, None, stride)) * factor
            assert np.allclose(v[:, j], want, rtol=1e-12, atol=1e-12), (entity, ch)
    assert len(series["signals/flows"]) == len(hydraulics.FLOW_NAMES) == 13
    nominal = [it for it in series["controller/estimates/a4_hat"] if it[1] == "nominal:a4_hat"]
    assert nominal and result.meta["nominal_estimates"]["a4_hat"] > 0.0


@pytest.mark.parametrize("k", [1, 3])
def test_a_series_column_is_reruns_own_column_of_the_same_block(k: int) -> None:
    """The series are handed to rerun as their blocks (writing._scalars, no copy): the same
    descriptor and the same Arrow column, value for value (NaN and -0.0 included), as
    ``rr.Scalars.columns`` makes of the block."""
    block = np.random.default_rng(3).normal(size=(257, k))
    block[5, 0], block[7, k - 1] = np.nan, -0.0
    offsets = np.arange(0, block.size + 1, k, dtype=np.int32)
    mine = record.writing._scalars(block, offsets)
    theirs = list(rr.Scalars.columns(scalars=block if k > 1 else block[:, 0].copy()))
    assert len(mine) == len(theirs) == 1
    assert mine[0].component_descriptor() == theirs[0].component_descriptor()
    a, b = mine[0].as_arrow_array(), theirs[0].as_arrow_array()
    assert a.type == b.type and len(a) == len(b) == 257
    assert np.array_equal(a.offsets.to_numpy(), b.offsets.to_numpy())
    va, vb = a.values.to_numpy(), b.values.to_numpy()
    assert np.array_equal(va, vb, equal_nan=True)
    assert np.array_equal(np.signbit(va), np.signbit(vb))


def test_scene_entities_follow_the_result(run_and_recording) -> None:
    """Body poses, oil columns and the load arrow at the 50 Hz scene samples (float32: 1e-6)."""
    result, path = run_and_recording
    paths = entity_paths(path)
    for must in ("/world/barrel/barrel_tube", "/world/piston/rod", "/world/load/load_block",
                 "/world/power_unit/motor_housing", "/world/power_unit/accumulator_shell",
                 "/world/barrel/oil/a", "/world/barrel/oil/b", "/world/load_force",
                 "/world/power_unit/rotor", "/world/pressure_scale", "/events", "/meta"):
        assert must in paths, must
    s = record.stride_for(result, 50.0)
    x = result["x"][::s]
    _, pos = read_component(path, "world/piston", "Transform3D:translation")
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    x0_world = model.body("barrel").pos[0] + model.body("piston").pos[0]
    assert np.allclose(pos[:, 0], x0_world + x, atol=1e-6)
    _, length_a = read_component(path, "world/barrel/oil/a", "Cylinders3D:lengths")
    _, length_b = read_component(path, "world/barrel/oil/b", "Cylinders3D:lengths")
    free = length_a > 1.5e-4               # off the retracted stop (drawn at least 0.1 mm long)
    assert free.sum() > 10
    total = length_a[free] + length_b[free]
    assert np.allclose(total, total[0], atol=1e-5)                      # the sum is fixed
    assert np.allclose(length_a[free] - length_a[free][0], x[free] - x[free][0], atol=1e-6)
    _, colors = read_component(path, "world/barrel/oil/a", "Cylinders3D:colors")
    assert len(colors) == len(x)


def test_events_and_metadata(run_and_recording) -> None:
    _, path = run_and_recording
    texts = []
    for ch in RrdReader(str(path)).stream().filter(content="/events"):
        rb = ch.to_record_batch()
        if "TextLog:text" in rb.schema.names:
            texts += [str(x) for x in pc.list_flatten(rb.column("TextLog:text")).to_pylist()]
    assert any("eq. 31 satisfied" in t for t in texts)
    assert any("end stop" in t for t in texts)        # the sine starts on the retracted stop


def _meta(path: Path) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    for ch in RrdReader(str(path)).stream().filter(content="/meta"):
        rb = ch.to_record_batch()
        out.update({n: pc.list_flatten(rb.column(n)).to_pylist() for n in rb.schema.names
                    if "RowId" not in n})
    return out


def test_a_metadata_key_keeps_its_value_whatever_an_earlier_recording_held(
        run_and_recording, tmp_path: Path) -> None:
    """Recordings written one after another in one process (a sweep's, the paper's figures)
    each keep every metadata value, also where an earlier one held another type for the same
    key (a sensor's sample period: none without a sensor model, a float with one)."""
    result, _ = run_and_recording
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    for i, period in enumerate((None, 0.0005, "none", 7)):
        out = tmp_path / f"{i}.rrd"
        record.write(out, result, model=model, series_hz=50.0,
                     metadata={"sensing": {"sample_period_s": period}, "duration_s": 0.5})
        meta = _meta(out)
        assert meta["sensing.sample_period_s"] == ["none" if period is None else period]
        assert meta["duration_s"] == [0.5]
    out = tmp_path / "odd.rrd"          # what Arrow has no type for is kept as its text
    record.write(out, result, model=model, series_hz=50.0,
                 metadata={"file": Path("/a/b.csv"), "big": 2**70, "gain": np.float64(2.5),
                           "on": np.bool_(True)})
    meta = _meta(out)
    assert meta["file"] == ["/a/b.csv"] and meta["big"] == [str(2**70)]
    assert meta["gain"] == [2.5] and meta["on"] == [True]


def test_rerun_verify_passes(run_and_recording) -> None:
    _, path = run_and_recording
    r = subprocess.run([str(RERUN_CLI), "rrd", "verify", str(path)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_diverged_run_leaves_a_valid_recording(tmp_path: Path) -> None:
    out = tmp_path / "div.rrd"
    r = subprocess.run([sys.executable, "-m", "twin.cli", "run", "open-loop-step", "--set",
                        "dt_s=4e-3", "--set", "duration_s=20.0", "--set", "x0_m=0.01", "--set",
                        "fidelity=paper", "--rrd", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 3
    t_div = float(r.stderr.split("t = ")[1].split(" s")[0])
    v = subprocess.run([str(RERUN_CLI), "rrd", "verify", str(out)], capture_output=True,
                       text=True, timeout=120)
    assert v.returncode == 0, v.stderr
    t, x = read_component(out, "signals/position")
    assert 0.0 < t[-1] <= t_div
    errors = []
    for ch in RrdReader(str(out)).stream().filter(content="/events"):
        rb = ch.to_record_batch()
        if "TextLog:level" in rb.schema.names:
            lv = pc.list_flatten(rb.column("TextLog:level")).to_pylist()
            tx = pc.list_flatten(rb.column("TextLog:text")).to_pylist()
            tt = rb.column("sim_time").cast(pa.int64()).to_numpy(zero_copy_only=False) * 1e-9
            errors += [(ti, s) for ti, lvl, s in zip(tt, lv, tx, strict=True) if lvl == "ERROR"]
    assert len(errors) == 1 and abs(errors[0][0] - t_div) < 1e-6 and "diverged" in errors[0][1]
    views = [v for v in _stored_layout(out)[1].values()
             if v.get("class_identifier") == "TimeSeries"]
    end = round(20e9 * (1.0 + record.layout.TICK_PAD))       # the whole run (+ the tick pad)
    assert views and all(v["view_range"]["end"] == end for v in views)  # not t_div


@pytest.mark.parametrize("target", ["/nonexistent-dir/run.rrd", "{tmp}"])
def test_unwritable_rrd_path_fails_before_the_run(tmp_path: Path, target: str) -> None:
    target = target.replace("{tmp}", str(tmp_path))      # a folder is not a file
    r = subprocess.run([sys.executable, "-m", "twin.cli", "run", "simple-sine", "--rrd", target],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.startswith(("ddh-twin: error: --rrd: cannot write",
                                "ddh-twin: error: --rrd: got "))
    assert len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""                                  # nothing was simulated


def test_paper_figure_recording_has_both_controllers(tmp_path: Path) -> None:
    from twin.experiments import paper
    traces = paper.Traces(rate_hz=1000.0)
    for case in ("simple-sine-f1", "simple-sine-f2"):
        for ctl in ("absmc", "pid"):
            paper.run_case(case, ctl, "paper", {"duration_s": 0.2}, on_result=traces)
    out = record.write_figure(tmp_path / "fig6.rrd", 6, paper.FIGURES[6], traces.data,
                              fidelity="paper")
    assert subprocess.run([str(RERUN_CLI), "rrd", "verify", str(out)], capture_output=True,
                          timeout=120).returncode == 0
    for load in ("F1", "F2"):
        for ctl in ("absmc", "pid"):
            t, e = read_component(out, f"fig6/{load}/error/{ctl}")
            tr = traces.data[(f"simple-sine-{load.lower()}", ctl)]
            assert np.allclose(e, tr["e"] * 1e3, rtol=1e-12, atol=1e-15)
        _, yd = read_component(out, f"fig6/{load}/position/y_d")
        assert len(yd) == 200


class _OwnController(Controller):
    """A user's controller declaring one channel of its own: the recorder must draw it."""

    name = "mine"
    channels = (Channel("my_gain_state", "Pa", "mine", "my state"),)

    def reset(self, plant: object, period_s: float) -> None:
        self.internals = (0.0,)

    def update(self, t, y, ref):
        self.internals = (1e5 * t,)
        return 1.0


def test_a_new_controllers_declared_channels_are_recorded(tmp_path: Path) -> None:
    from twin.physics.plant import Plant
    from twin.physics.signals import Constant
    from twin.simulation.runner import simulate
    r = simulate(Plant(), _OwnController(), Constant(0.0), 0.2, x0=0.1)
    series = record.series_for(r)
    assert series["controller/mine"] == [("my state", "my_gain_state", 1e-5)]
    assert record.controller_panels(r)["controller/mine"][0] == "mine: my state [bar]"
    out = record.write(tmp_path / "mine.rrd", r, model=mujoco.MjModel.from_xml_path(
        str(model_path())), metadata={})
    t, v = read_component(out, "controller/mine")
    assert len(t) == 200 and v[-1] == pytest.approx(1e5 * 0.199 * 1e-5)


def _blueprint_origins(path: Path) -> tuple[str, set[str]]:
    """(application id, every view origin and every entity a view's contents name outright)
    of the blueprint stored in a recording."""
    reader = RrdReader(str(path))
    store = reader.blueprints()[0]
    origins: set[str] = set()
    for ch in reader.stream(store=store):
        rb = ch.to_record_batch()
        for col in ("ViewBlueprint:space_origin", "ViewContents:query"):
            if col in rb.schema.names:
                for row in rb.column(col).to_pylist():
                    origins.update(o for o in (row or []) if o and not o.startswith("$"))
    return store.application_id, origins


@pytest.mark.parametrize(("case", "controller", "sets"), [
    ("open-loop-step", None, ()),                                 # no reference: no error
    ("boom-pick", "p-ff", ()),                                   # no events in 0.3 s
    ("simple-sine-f1", "pid", ("fidelity=full",)),               # rated torque, raw command
    ("simple-sine-f1", "absmc", ("sensing.position_noise_m=1e-6",)),     # measured panels
])
def test_a_layout_names_only_what_its_recording_holds(tmp_path: Path, case: str,
                                                      controller: str | None, sets) -> None:
    scn = scenario.load(case, ("duration_s=0.3", *sets), controller=controller)
    result, _ = assembly.execute(scn)
    path = record.write_scenario_run(tmp_path / "run.rrd", result, scn)
    have = entity_paths(path)
    _, named = _blueprint_origins(path)
    assert len(named) >= 9
    for entity in named:
        assert any(p == entity or p.startswith(entity.rstrip("/") + "/") for p in have), entity


def test_recordings_opened_together_keep_their_own_layouts(tmp_path: Path) -> None:
    """An ABSMC and a PID run: different application ids (the viewer keeps one layout per id)
    and names that say scenario, fidelity and controller; each stored blueprint names only
    entities its own recording has (the ABSMC one its estimates)."""
    paths = {}
    for kind in ("absmc", "pid"):
        scn = scenario.load("simple-sine-f1", ("duration_s=0.3",), controller=kind)
        result, _ = assembly.execute(scn)
        paths[kind] = record.write_scenario_run(tmp_path / f"{kind}.rrd", result, scn)
    ids = {}
    for kind, path in paths.items():
        app_id, origins = _blueprint_origins(path)
        ids[kind] = app_id
        have = entity_paths(path)
        for origin in origins:
            assert any(p == origin or p.startswith(origin.rstrip("/") + "/") for p in have), \
                (kind, origin)
        rec = RrdReader(str(path)).recordings()[0]
        assert rec.application_id == app_id
    assert ids["absmc"] != ids["pid"]
    assert any("/controller/estimates/a4_hat" == o for o in _blueprint_origins(paths["absmc"])[1])
    assert not any("estimates" in o for o in _blueprint_origins(paths["pid"])[1])


def test_readable_series_events_and_scale(tmp_path: Path) -> None:
    """Full fidelity: every series aggregates MinMax; the speed panel has the command the drive
    receives (within its limit) beside the raw one; events are intervals, fewer than the raw
    switches and none capped; the oil colour scale is the run's range. Paper fidelity ABSMC:
    the error reads in um."""
    scn = scenario.load("simple-sine-f1", ("fidelity=full", "duration_s=1.0"))
    result, _ = assembly.execute(scn)
    path = record.write_scenario_run(tmp_path / "full.rrd", result, scn)
    stream = RrdReader(str(path)).stream().filter(is_static=True)
    policies = [row for ch in stream for name in ch.to_record_batch().schema.names
                if name == "SeriesLines:aggregation_policy"
                for row in ch.to_record_batch().column(name).to_pylist()]
    assert policies and all(p is not None for p in policies)
    series = record.series_for(result)
    limited = record.channel_values(result, series["signals/motor/speed"][0][1])
    assert np.max(np.abs(limited)) <= scn.true_plant.motor.speed_limit_rev_per_s
    assert "signals/motor/command" in series
    ev = record.events(result)
    assert ev and all(" from " in e[2] and " to " in e[2] for e in ev)
    assert not any("not listed" in e[2] for e in ev)
    lo, hi = record.pressure_scale_bar(result)
    p_bar = np.concatenate([result["p_a"], result["p_b"]]) * 1e-5
    assert lo <= p_bar.min() and hi >= p_bar.max() and hi - lo < 200.0
    paper_run, _ = assembly.execute(scenario.load("simple-sine-f1", ("duration_s=2.0",)))
    assert record.error_unit(paper_run) == ("um", 1e6)


def _sweep_run(tmp_path: Path, text: str, index: int) -> dict:
    """Run ``index`` of the sweep file ``text`` (written as s.toml), its recording into
    ``tmp_path``: the row."""
    from twin.experiments import sweep
    f = tmp_path / "s.toml"
    f.write_text(text)
    sw = sweep.load(f)
    return sweep.run_one(sw, sw.runs[index], str(tmp_path))


def test_a_sweeps_diverged_run_gets_a_marked_recording(tmp_path: Path) -> None:
    row = _sweep_run(tmp_path, 'base = "open-loop-step"\n[set]\ndt_s = 4e-3\nduration_s = 20.0\n'
                     'x0_m = 0.01\nfidelity = "paper"\n[grid]\n"seed" = [0]\n', 0)
    assert row["status"] == "diverged"
    out = tmp_path / "run00000-diverged.rrd"
    assert out.is_file()
    texts = []
    for ch in RrdReader(str(out)).stream().filter(content="/events"):
        rb = ch.to_record_batch()
        if "TextLog:text" in rb.schema.names:
            texts += [str(x) for x in pc.list_flatten(rb.column("TextLog:text")).to_pylist()]
    assert any("diverged" in t for t in texts)


def test_live_viewing_sends_the_same_recording_to_a_viewer(tmp_path: Path) -> None:
    """--spawn / --connect hand the stream and its layout to a sink (rec.spawn or
    rec.connect_grpc) instead of a file; a sink that saves shows it carries the whole
    recording and the layout."""
    scn = scenario.load("simple-sine-f1", ("duration_s=0.2",))
    result, _ = assembly.execute(scn)
    live = tmp_path / "live.rrd"

    def sink(rec: rr.RecordingStream, layout: object) -> None:
        rec.save(str(live), default_blueprint=layout)  # type: ignore[arg-type]

    record.write_scenario_run("ignored", result, scn, sink=sink)
    assert not Path("ignored").exists()
    assert "/signals/position" in entity_paths(live) and "/world/load" in entity_paths(live)
    assert _blueprint_origins(live)[0] == "ddh_twin_run_absmc"
    from twin.cli import main
    assert main(["run", "simple-sine", "--connect", "http://nowhere"]) == 2


def test_live_stream_sends_rows_while_the_run_goes(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """--spawn / --connect stream: the runner's observer sends the series block by block while
    the run simulates, and finishing it sends the rest, the scene and the events; the result is
    the same series as the file written after the run."""
    scn = scenario.load("simple-sine-f1", ("duration_s=0.5",))
    live = tmp_path / "live.rrd"

    def saving_sink(spawn: bool, connect: object) -> object:
        def sink(rec: rr.RecordingStream, layout: object) -> None:
            rec.save(str(live), default_blueprint=layout)  # type: ignore[arg-type]
        return sink

    monkeypatch.setattr(record.writing, "live_sink", saving_sink)
    stream = record.live_stream(scn, True, None, 1000.0)
    seen: list[int] = []

    def observer(partial: object) -> None:
        stream(partial)  # type: ignore[arg-type]
        seen.append(stream.sent)

    result, _ = assembly.execute(scn, observer=observer)
    assert len(seen) >= 4 and seen[0] < len(result)           # rows went out during the run
    record.write_scenario_run("ignored", result, scn, stream=stream)
    file = record.write_scenario_run(tmp_path / "file.rrd", result, scn)
    t_live, x_live = read_component(live, "signals/position")
    t_file, x_file = read_component(file, "signals/position")
    assert np.array_equal(t_live, t_file) and np.array_equal(x_live, x_file)
    assert "/world/load" in entity_paths(live)


# -- the first-open layout: labelled axes, legends off the data ---------------------------------

@pytest.mark.parametrize(("lo", "hi", "plot_h", "want"), [
    (-7.4, 1.9, 142.0, (-10.279, 2.179, 10.0)),      # the full-fidelity error [mm]: reaches -10
    (0.0, 300.0, 142.0, (-9.0, 309.0, 100.0)),       # a stroke [mm]: labelled as it is, 3 % pad
    (-8.04, 6.57, 142.0, (-10.4383, 7.0083, 10.0)),  # the paper-fidelity error [um]
    (5.0, 57.0, 142.0, (3.44, 58.56, 10.0)),         # pressures [bar]
    (-100.0, 715.0, 190.0, (-100.0 - 24.318181818181817, 715.0 + 24.318181818181817,
                            100.0)),                 # the pad shrinks to keep step 100
    (0.0, 0.0, 100.0, (-1.03, 0.53, 1.0)),           # constant zero: a unit span
])
def test_axis_range_gives_two_labels(lo: float, hi: float, plot_h: float, want) -> None:
    assert record.axis_range(lo, hi, plot_h) == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_axis_range_is_the_smallest_labelled_range() -> None:
    """For spans over 12 decades: the range holds the data and two of the step's grid lines,
    those lines are LABEL_GAP_PT apart at least, and one step smaller would not be (on plots
    of 70 points or more a smaller step reaching a second line always fits, so the data's
    own span decides)."""
    rng = np.random.default_rng(5)
    for _ in range(400):
        centre, span = rng.normal() * 10.0 ** rng.uniform(-6, 6), 10.0 ** rng.uniform(-6, 6)
        lo, hi = centre - span * rng.uniform(), centre + span * rng.uniform()
        plot_h = rng.uniform(70.0, 400.0)
        a, b, step = record.axis_range(lo, hi, plot_h)
        assert a <= lo and b >= hi
        assert np.floor(b / step + 1e-9) - np.ceil(a / step - 1e-9) >= 1
        assert step * plot_h / (b - a) >= record.LABEL_GAP_PT * (1 - 1e-12)
        assert step / 10 * plot_h / (hi - lo) < record.LABEL_GAP_PT


def _samples_in_box(t, cols, box) -> int:
    """Samples strictly inside a legend box (one touching its edge is outside: the layout
    puts the edge on the nearest sample)."""
    t0, t1, y0, y1 = box
    eps = 1e-9 * max(abs(y1 - y0), 1e-300)
    inside = (t >= t0) & (t <= t1)
    return int(sum(np.count_nonzero((c[inside] > y0 + eps) & (c[inside] < y1 - eps))
                   for c in cols))


def test_legend_goes_where_there_is_no_data() -> None:
    """A decay from the top left leaves the other corners free (no range change); a sine over
    the whole plot gets head or foot room with its labelled step kept; noise in every corner
    falls back to the least covered corner with the range unchanged; no data: no range."""
    t = np.linspace(0.0, 20.0, 4001)
    decay = [100.0 * np.exp(-t / 2.0), 80.0 * np.exp(-t / 3.0)]
    corner, rng = record.legend_layout(t, decay, ["a", "b"])
    assert corner != "LeftTop" and rng == record.axis_range(float(np.min(decay)),
                                                            float(np.max(decay)),
                                                            record.RUN_PLOT_PT[1])[:2]
    assert _samples_in_box(t, decay, record.legend_box(0.0, 20.0, rng, ["a", "b"], corner)) == 0
    sine = [300.0 * (0.5 - 0.5 * np.cos(2 * np.pi * t / 10.0)), 290.0 * np.sin(t) ** 2]
    corner, rng = record.legend_layout(t, sine, ["x", "y_d"])
    assert rng[1] - rng[0] > 300.0
    assert _samples_in_box(t, sine, record.legend_box(0.0, 20.0, rng, ["x", "y_d"], corner)) == 0
    # five rows cover three quarters of the plot: freeing a corner would grow the range (the
    # data fill -3.1..3.1, nearly the widest labelled at step 1) beyond MAX_GROWTH times its
    # own: no corner (the title names the series instead) and the data's own range
    noise = [np.random.default_rng(1).uniform(-3.1, 3.1, t.size) for _ in range(5)]
    corner, rng = record.legend_layout(t, noise, ["p", "q", "r", "s", "u"])
    assert corner is None
    assert rng == record.axis_range(float(np.min(noise)), float(np.max(noise)),
                                    record.RUN_PLOT_PT[1])[:2]
    # pressures up to 465 bar everywhere: a corner would need 0-1000 (two labels, the data in
    # less than half the plot): the range keeps its own 0-480 (labelled every 100), no corner
    p = [np.random.default_rng(2).uniform(0.0, 465.0, t.size) for _ in range(3)]
    corner, rng = record.legend_layout(t, p, ["p_A", "p_B", "p_acc"], (232.0, 143.0))
    own = record.axis_range(float(np.min(p)), float(np.max(p)), 143.0)
    assert corner is None and rng == own[:2] and own[2] == 100.0 and rng[1] < 500.0
    assert record.legend_layout(t, [np.full(t.size, np.nan)], ["a", "b"]) == ("LeftTop", None)
    # a diverging run's last rows: a span beyond float range leaves the range to the viewer
    assert record.legend_layout(t[:2], [np.array([-1e308, 1e308])], ["a", "b"]) == (
        "LeftTop", None)
    assert record.legend_layout(t[:2], [np.array([1e300, 1e300])], []) == (
        "LeftTop", pytest.approx((0.894e300, 1.106e300), rel=1e-12))   # 20 % span, 3 % pad


def test_a_legend_that_would_cover_data_becomes_the_titles_colour_key() -> None:
    """Where no corner is free, legend_args hides the legend and the title names each series
    by its colour; where one is free, the title is the panel's own; colour words by hue."""
    t = np.linspace(0.0, 20.0, 4001)
    noise = [np.random.default_rng(1).uniform(-3.1, 3.1, t.size) for _ in range(3)]
    colors = [(220, 60, 50), (60, 110, 220), (150, 150, 150)]
    args = record.layout.legend_args(t, noise, ["p_A", "p_B", "p_acc"], (232.0, 60.0),
                                     name="Pressures [bar]", colors=colors)
    assert args["name"] == "p_A red, p_B blue, p_acc grey [bar] (Pressures)"
    assert args["plot_legend"].visible.as_arrow_array().to_pylist() == [False]
    decay = [100.0 * np.exp(-t / 2.0), 80.0 * np.exp(-t / 3.0)]
    args = record.layout.legend_args(t, decay, ["a", "b"], name="Decay [-]", colors=colors[:2])
    assert args["name"] == "Decay [-]"
    assert args["plot_legend"].visible.as_arrow_array().to_pylist() == [True]
    # no data yet (a live stream's first layout): keyed in the title, the viewer's range
    args = record.layout.legend_args(None, [], ["a", "b"], name="Decay [-]", colors=colors[:2])
    assert args["name"] == "a red, b blue [-] (Decay)" and "axis_y" not in args
    assert args["plot_legend"].visible.as_arrow_array().to_pylist() == [False]
    words = {(220, 60, 50): "red", (60, 110, 220): "blue", (80, 180, 80): "green",
             (230, 140, 30): "orange", (230, 200, 60): "yellow", (60, 200, 200): "cyan",
             (230, 100, 160): "pink", (150, 150, 150): "grey", (157, 182, 237): "light blue",
             (0, 158, 115): "green", (200, 120, 220): "violet"}
    assert {c: record.layout.colour_name(c) for c in words} == words


def test_a_start_transient_does_not_set_the_steady_view() -> None:
    """An error that starts at -7.4 mm and settles to a 0.5 mm ripple: the plot's range is
    the ripple's own labelled range (the first second clipped to it for the legend), and the
    title says the first second is off scale; without a transient (or in a run under 4 s,
    or without settle_s) nothing changes."""
    t = np.linspace(0.0, 20.0, 20001)
    ripple = 0.5 * np.sin(2 * np.pi * t)
    e = -7.4 * np.exp(-t / 0.1) + ripple
    args = record.layout.legend_args(t, [e], [], name="Tracking error [mm]", settle_s=1.0)
    assert args["name"] == "Tracking error [mm], first 1 s off scale"
    want = record.axis_range(float(e[t >= 1.0].min()), float(e[t >= 1.0].max()),
                             record.RUN_PLOT_PT[1])[:2]
    assert args["axis_y"].range.as_arrow_array().to_pylist()[0] == pytest.approx(list(want))
    plain = record.layout.legend_args(t, [ripple], [], name="Tracking error [mm]",
                                      settle_s=1.0)
    assert plain["name"] == "Tracking error [mm]"
    short = t <= 3.0
    assert record.layout.steady_columns(t[short], [e[short]], 1.0)[1] == ""
    assert record.layout.steady_columns(t, [e], None)[1] == ""
    cols, note, _ = record.layout.steady_columns(t, [e], 1.0)
    assert note and float(cols[0].min()) == float(e[t >= 1.0].min())     # clipped to it
    holed = e.copy()
    holed[[5, 40, 9000]] = [np.nan, np.inf, -np.inf]      # not data: they neither set nor clip
    cols, note, _ = record.layout.steady_columns(t, [holed, ripple], 1.0)
    late = t >= 1.0
    lo = min(float(e[late].min()), float(ripple[late].min()))
    hi = max(float(e[late].max()), float(ripple[late].max()))
    assert note and float(cols[0][np.isfinite(cols[0])].min()) == lo
    assert np.isnan(cols[0][5]) and cols[0][40] == hi and cols[0][9000] == holed[9000]
    # the span it hands on to the legend's placement (found on its way, not computed again)
    # is that of the columns it returns, exactly: clipped, unclipped, with holes, too short
    for case in ([holed, ripple], [e], [ripple], [np.full(t.size, np.nan)]):
        for tt, cc in ((t, case), (t[short], [c[short] for c in case])):
            cols, _, span = record.layout.steady_columns(tt, cc, 1.0)
            assert span is None or span == record.layout._span(cols)
    assert record.layout.steady_columns(t, [e], 1.0)[2] is not None
    assert record.layout.legend_layout(t, [e], ["a", "b"], span=record.layout._span([e])) == (
        record.layout.legend_layout(t, [e], ["a", "b"]))


def test_a_span_is_that_of_the_finite_values() -> None:
    """The range a plot and its legend are fitted to: min and max over the finite values of
    every column (NaN and inf are not data); none without finite values."""
    span = record.layout._span
    assert span([np.array([1.0, np.nan, -2.0]), np.array([np.inf, 0.5]), np.zeros(0)]) == (
        -2.0, 1.0)
    assert span([np.array([np.nan, np.inf])]) is None and span([]) is None


def _stored_layout(path: Path) -> tuple[dict[str, int], dict[str, dict]]:
    """(panel states by panel, views by id: origin, legend corner and visibility, y range)."""
    reader = RrdReader(str(path))
    states: dict[str, int] = {}
    views: dict[str, dict] = {}
    for ch in reader.stream(store=reader.blueprints()[0]):
        rb, p = ch.to_record_batch(), str(ch.entity_path)
        cols = {c: rb.column(c).to_pylist()[-1] for c in rb.schema.names if ":" in c}
        for c, v in cols.items():
            if c.endswith(("PanelBlueprint:state", "TimePanelBlueprint:state")):
                states[p.strip("/")] = v[0]
        if p.startswith("/view/"):
            view = views.setdefault(p.split("/")[2], {})
            for c, v in cols.items():
                view[c.split(":")[-1]] = v[0] if v else None
    return states, views


def test_stored_layout_opens_collapsed_with_legends_off_the_data(tmp_path: Path) -> None:
    """A full-fidelity ABSMC recording: side and time panels collapsed; every plot's time axis
    opens on the whole run; each plot's stored y range holds its data; every visible legend
    covers no sample of its panel; every hidden one is a colour key in its panel's title."""
    scn = scenario.load("simple-sine-f1", ("fidelity=full", "duration_s=2.0",
                                           "controller.projection=true"))
    result, _ = assembly.execute(scn)
    path = record.write_scenario_run(tmp_path / "run.rrd", result, scn)
    states, views = _stored_layout(path)
    collapsed = rrb_state("Collapsed")
    assert states == {"blueprint_panel": collapsed, "selection_panel": collapsed,
                      "time_panel": collapsed}
    have = entity_paths(path)
    series_views = [v for v in views.values() if v.get("class_identifier") == "TimeSeries"]
    end = round(2e9 * (1.0 + record.layout.TICK_PAD))   # the whole 2 s (+ the tick pad), ns
    assert series_views and all(v.get("view_range") == {"start": 0, "end": end}
                                for v in series_views)
    corners = {c.value: c.name for c in rr.blueprint.components.Corner2D}
    series = record.series_for(result)
    plot_pt = record.run_grid(series)[1]
    checked = freed = 0
    for view in views.values():
        origin = view.get("space_origin")
        if view.get("class_identifier") != "TimeSeries" or origin not in have:
            continue
        t, v = read_component(path, origin.lstrip("/"))
        cols = [v] if v.ndim == 1 else list(v.T)
        lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
        a, b = view["range"]
        assert a <= lo and b >= hi, (origin, view["range"], lo, hi)
        if not view.get("visible"):
            continue
        names = [it[0] for it in series[origin.lstrip("/")]]
        box = record.legend_box(float(t[0]), float(t[-1]), (a, b), names, corners[view["corner"]],
                                plot_pt)
        checked += 1
        if _samples_in_box(t, cols, box) == 0:
            freed += 1
        else:
            assert (a, b) == record.axis_range(lo, hi, plot_pt[1])[:2], origin
    print(f"legends checked {checked}, free of data {freed}")
    assert freed == checked >= 2, (checked, freed)
    # a panel of several series without a legend keys them in its title (an estimate by
    # its grey nominal); the flows alone leave their colours to the viewer
    keyed = 0
    for view in series_views:
        path = str(view.get("space_origin")).lstrip("/")
        if view.get("visible") or len(series.get(path, ())) < 2 or path == "signals/flows":
            continue
        title = str(view.get("display_name"))
        assert ("grey = nominal" in title if "/estimates/" in path
                else all(f"{n} " in title for n, *_ in series[path])), (path, title)
        keyed += 1
    assert keyed >= 4 and checked + keyed >= 9, (checked, keyed)


def rrb_state(name: str) -> int:
    return getattr(rr.blueprint.components.PanelState, name).value


def test_a_controller_panel_never_mixes_units() -> None:
    """ABSMC declares e1 [mm], e2 [mm/s], e3 [mm/s^2] in one panel "errors": the recorder
    splits it by unit; each panel's title carries its one unit; single-unit panels keep their
    plain path."""
    result, _ = assembly.execute(scenario.load("simple-sine-f1", ("duration_s=0.05",)))
    panels = record.controller_panels(result)
    assert {p for p in panels if p.startswith("controller/errors")} == {
        "controller/errors_mm", "controller/errors_mm_per_s", "controller/errors_mm_per_s2"}
    assert panels["controller/errors_mm_per_s2"] == ("errors: e3 [mm/s^2]",
                                                     [("e3", "e3", 1e3)])
    assert panels["controller/u"][0] == "u = n_cmd [rev/s]"
    assert "controller/s" in panels and "controller/u" in panels
    by_name = {ch.name: ch for ch in result.meta["controller_channels"]}
    for path, (title, items) in panels.items():
        units = {by_name[ch].display[0] for _, ch, _ in items if not ch.startswith("nominal:")}
        assert len(units) == 1 and title.endswith(f"[{units.pop()}]"), path


SPARE = record.series.SPARE_COLORS


def test_series_colours_tell_the_lines_apart() -> None:
    """A measured value is orange over its true value in blue, alone it takes the true
    value's colour; an estimate is orange beside its grey nominal; a panel with some fixed
    colours never leaves the rest black; a panel with none is left to the viewer."""
    meas = record.series_colors([("v", "v", 1.0), ("v estimated", "v_meas", 1.0)])
    assert meas == [record.TRUE_COLOR, record.ESTIMATE_COLOR]
    assert record.series_colors([("p_A measured", "p_a_meas", 1.0),
                                 ("p_B measured", "p_b_meas", 1.0)]) == [
        record.SERIES_COLORS["p_a"], record.SERIES_COLORS["p_b"]]
    assert record.series_colors([("tau1_hat", "tau1_hat", 1.0),
                                 ("nominal", "nominal:tau1_hat", 1.0)]) == [
        record.ESTIMATE_COLOR, record.NOMINAL_COLOR]
    mixed = record.series_colors([("x", "x", 1.0), ("mine", "mine", 1.0), ("b", "b", 1.0)])
    assert mixed is not None and (0, 0, 0) not in mixed and len(set(mixed)) == 3
    # none fixed: the spare colours (so that a title can name them), or the viewer's own
    # where there are more series than spare colours (the flows)
    assert record.series_colors([("a", "a", 1.0), ("b", "b", 1.0)]) == SPARE[:2]
    many = [(f"q{i}", f"q{i}", 1.0) for i in range(len(SPARE) + 1)]
    assert record.series_colors(many) is None


def test_a_run_diverged_before_its_first_row_opens_on_its_event(tmp_path: Path) -> None:
    from twin.simulation.runner import Result
    scn = scenario.load("simple-sine-f1", ("duration_s=0.01",))
    r, _ = assembly.execute(scn)
    empty = Result(r.names, r.data[:0], r.meta)
    out = record.write(tmp_path / "zero.rrd", empty, model=mujoco.MjModel.from_xml_path(
        str(model_path())), metadata={}, diverged="diverged at t = 0 s", diverged_at_s=0.0)
    assert _blueprint_origins(out)[1] == {"/events"}
    assert {"/events", "/meta"} <= entity_paths(out)


def test_the_recorder_takes_the_drive_from_the_result() -> None:
    """The drive that ran decides the saturation events and the limited-command panel, not the
    fidelity: a PI drive at paper fidelity with an 8 N*m limit under F1 saturates and says so; an
    ideal drive at full fidelity has no torque limit, so no torque event, and its speed limit
    is the one it keeps."""
    pi = scenario.load("simple-sine-f1", ("duration_s=1.0", "plant.motor.drive=pi",
                                          "plant.motor.torque_limit_Nm=8.0"))
    result, _ = assembly.execute(pi)
    assert result.meta["drive"] == {"kind": "pi", "speed_limit_rev_per_s": 50.0,
                                    "torque_limit_Nm": 8.0, "rated_torque_Nm": 4.5,
                                    "command_limit": 50.0, "command": "speed"}
    assert any(e[2].startswith("motor torque saturated") for e in record.events(result))
    assert "signals/motor/command" in record.series_for(result)
    ideal = scenario.load("simple-sine-f1", ("duration_s=1.0", "fidelity=full",
                                             "plant.motor.drive=ideal"))
    result, _ = assembly.execute(ideal)
    assert result.meta["drive"]["torque_limit_Nm"] is None
    assert result.meta["drive"]["speed_limit_rev_per_s"] == 50.0
    assert not any("torque saturated" in e[2] for e in record.events(result))
    paper, _ = assembly.execute(scenario.load("simple-sine-f1", ("duration_s=0.2",)))
    assert paper.meta["drive"]["speed_limit_rev_per_s"] is None     # the paper's n = u
    assert "signals/motor/command" not in record.series_for(paper)


def test_no_series_vanishes_under_another() -> None:
    """Each series drawn later is thinner: two that coincide (an ideal drive's T_motor and
    T_pumps) show as a border and a line; the pairs of several hues (p_A, p_B with their
    measured values) keep their hues, the measured one lighter."""
    from twin.record.writing import series_widths
    assert series_widths(1) == [1.5]
    assert series_widths(2) == [3.0, 1.0]
    w = series_widths(5)
    assert all(a > b for a, b in zip(w, w[1:], strict=False)) and w[-1] == 1.0
    four = record.series_colors([("p_A measured", "p_a_meas", 1.0), ("p_A", "p_a", 1.0),
                                 ("p_B measured", "p_b_meas", 1.0), ("p_B", "p_b", 1.0)])
    assert four is not None and len(set(four)) == 4
    assert four[1] == record.SERIES_COLORS["p_a"] and four[3] == record.SERIES_COLORS["p_b"]
    assert four[0][0] > four[1][0] - 1 and sum(four[0]) > sum(four[1])   # lighter, same hue


def _document(path: Path) -> str:
    """The markdown text a recording holds at /document."""
    for ch in RrdReader(str(path)).stream().filter(content="/document"):
        rb = ch.to_record_batch()
        if "TextDocument:text" in rb.schema.names:
            return str(pc.list_flatten(rb.column("TextDocument:text")).to_pylist()[0])
    return ""


def test_the_energy_analysis_records_its_run_with_the_power_per_component(
        tmp_path: Path) -> None:
    """``analyze energy --rrd``: the run's recording with the power of exactly the components
    whose energy over the run is at least 1 % of the input's (the input first) in the second
    panel, then the shaft power and the plant's panels, no controller panel, and the balance
    table under the scene."""
    from conftest import run_cli
    sets = ("fidelity=full", "duration_s=2.0")
    out = tmp_path / "energy.rrd"
    r = run_cli("analyze", "energy", "simple-sine-f1", *sum((["--set", s] for s in sets), []),
                "--rrd", str(out))
    assert r.returncode == 0, r.stderr
    assert f"recording written to {out}" in r.stdout
    result, _ = assembly.execute(scenario.load("simple-sine-f1", sets))
    inp = result["energy_input_J"][-1] - result["energy_input_J"][0]
    shares = {ch: abs(result[ch][-1] - result[ch][0]) / abs(inp)
              for ch in record.series.POWER_LABELS if ch in result}
    big = [ch for ch, v in shares.items() if v >= 0.01]
    assert any(0.0 < v < 0.01 for v in shares.values())        # some are left out
    t, p = read_component(out, "signals/power_flows")
    assert p.shape[1] == len(big) >= 2, (p.shape, shares)
    assert float(np.sum(p[:-1, 0] * np.diff(t))) == pytest.approx(
        inp, rel=1e-12)                               # the input, first (measured equal)
    views = _stored_layout(out)[1].values()
    names = [str(v.get("display_name")) for v in views if v.get("class_identifier")
             == "TimeSeries"]
    assert "Position [mm]" in names and "Shaft power [W]" in names, names
    assert any(n.startswith("Power per component [W]") for n in names), names
    order = record.panel_paths(record.series_for(result), ("signals/power_flows",
                                                          "signals/power"))
    assert order[:3] == ["signals/position", "signals/power_flows", "signals/power"]
    assert not any(p.startswith("controller/") for p in order)
    assert not any(str(v.get("space_origin")).startswith("/controller") for v in views)
    doc = _document(out)
    assert "closure" in doc and "pump A" in doc and doc.startswith("```")


def test_a_sweeps_recording_says_what_its_run_varies(tmp_path: Path) -> None:
    row = _sweep_run(tmp_path, 'base = "simple-sine-f1"\n[set]\nduration_s = 0.2\n[grid]\n'
                     '"perturb.cylinder.mass_kg" = [1.0, 2.0]\n', 1)
    assert row["status"] == "ok"
    doc = _document(tmp_path / "run00001.rrd")
    assert doc.startswith("Run 1 of the sweep **s** (base simple-sine-f1)")
    assert "`perturb.cylinder.mass_kg` = 2" in doc


def test_the_scene_camera_steps_back_for_a_taller_view() -> None:
    """A scene alone in its column (a replay: no events) is 5/3 as tall as the run layout's:
    the eye moves back along the same line by that ratio and TALL_MARGIN; at the run layout's aspect
    or wider it stays where the scene was framed."""
    model = mujoco.MjModel.from_xml_path(str(model_path()))

    def eye_and_target(aspect: float) -> tuple[np.ndarray, np.ndarray]:
        cam = record.layout.camera(model, aspect)
        return (np.asarray(cam.position.as_arrow_array().to_pylist()[0]),
                np.asarray(cam.look_target.as_arrow_array().to_pylist()[0]))
    eye0, target = eye_and_target(record.layout.SCENE_ASPECT)
    wide, wide_target = eye_and_target(2.0 * record.layout.SCENE_ASPECT)
    assert np.array_equal(wide, eye0) and np.array_equal(wide_target, target)
    eye1, _ = eye_and_target(0.6 * record.layout.SCENE_ASPECT)
    assert np.allclose(eye1 - target, record.layout.TALL_MARGIN / 0.6 * (eye0 - target),
                       rtol=1e-6)                                                # (float32)


def _content(path: Path) -> dict[str, list[str]]:
    """Every chunk of a recording's data store by entity (and static or not): its columns'
    values as text, sorted by time; row ids, log time and the start time left out (they
    differ between any two writes)."""
    reader = RrdReader(str(path))
    out: dict[str, list[str]] = {}
    for store in reader.recordings():
        for ch in reader.stream(store=store):
            rb = ch.to_record_batch()
            names = sorted(n for n in rb.schema.names if "rowid" not in n.lower()
                           and n not in ("log_time", "RecordingInfo:start_time"))
            table = pa.Table.from_batches([rb]).select(names)
            if "sim_time" in names:
                table = table.sort_by("sim_time")
            out.setdefault(f"{ch.entity_path}|{ch.is_static}", []).append(
                repr({n: table.column(n).to_pylist() for n in names}))
    return {k: sorted(v) for k, v in out.items()}


def _bench_record() -> Any:
    spec = importlib.util.spec_from_file_location(
        "bench_record", Path(__file__).parents[2] / "scripts" / "bench_record.py")
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_the_benchmarks_floor_of_a_write_is_the_same_recording(tmp_path) -> None:
    """scripts/bench_record.py's rerun_replay_write (the floor a write is judged against):
    every call record.write makes, made again, gives the recording the write gives, chunk
    for chunk (and a layout), so the floor is of this content and no less."""
    bench = _bench_record()
    scn = scenario.load("simple-sine-f1", ("duration_s=0.3",))
    result, _ = assembly.execute(scn)
    model = mujoco.MjModel.from_xml_path(str(model_path()))
    record.write(tmp_path / "write.rrd", result, model=model,
                 metadata=record.scenario_metadata(scn), stability=result.meta["stability"])
    wall, calls = bench.rerun_replay_write(result, model, scn, keep=tmp_path / "replay.rrd")
    assert wall > 0.0 and calls > 40
    written, replayed = _content(tmp_path / "write.rrd"), _content(tmp_path / "replay.rrd")
    assert len(written) > 40 and "/signals/pressure|False" in written
    assert replayed == written
    reader = RrdReader(str(tmp_path / "replay.rrd"))
    assert len(list(reader.blueprints())) == 1


def test_the_benchmarks_say_how_much_cpu_the_host_took() -> None:
    """The benchmarks' last line: the CPU steal since they began, from /proc/stat's jiffies
    (steal is the 8th field), as a share of all CPU time; unknown without /proc/stat."""
    bench = _bench_record()
    now = bench.cpu_times()
    if Path("/proc/stat").exists():
        assert now is not None and 0 <= now[0] <= now[1]
        share = float(bench.steal_text((0, 0)).split(": ")[1].split(" %")[0])
        assert share == pytest.approx(100.0 * now[0] / now[1], abs=0.1)
    assert bench.steal_text(None).endswith("not known on this machine")


def test_rerun_floor_script_sends_the_series_the_write_sends(tmp_path) -> None:
    """scripts/rerun_floor.py: ``dump`` saves every series entity of the run's recording with
    the values the write sends (record.series_for, display units), ``time`` sends them with
    rerun alone and reports it; a bad ``--repeats`` is a one-line error with exit code 2."""
    script = Path(__file__).parents[2] / "scripts" / "rerun_floor.py"
    dumped = tmp_path / "series.npz"
    run = subprocess.run([sys.executable, str(script), "dump", str(dumped), "--duration-s",
                          "0.3"], capture_output=True, text=True, check=True)
    assert "entities" in run.stdout
    z = np.load(dumped)
    scn = scenario.load("simple-sine-f1", ("fidelity=full", "duration_s=0.3"))
    result, _ = assembly.execute(scn)
    series = record.series_for(result)
    assert list(z["entities"]) == list(series)
    i = list(series).index("signals/pressure")
    assert np.array_equal(z[f"series{i}"][:, 0], result["p_a"] * 1e-5)
    assert np.array_equal(z["t"], result.t)
    timed = subprocess.run([sys.executable, str(script), "time", str(dumped), "--repeats", "1"],
                           capture_output=True, text=True, check=True)
    assert f"{len(series)} entities x {len(result)} rows" in timed.stdout
    bad = subprocess.run([sys.executable, str(script), "time", str(dumped), "--repeats", "0"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--repeats must be at least 1" in bad.stderr
    assert "Traceback" not in bad.stderr
    calls = subprocess.run([sys.executable, str(script), "calls", "--repeats", "1"],
                           capture_output=True, text=True, check=True)
    assert "a 20-panel layout built" in calls.stdout and "send_blueprint" in calls.stdout
