"""The twin beside a live stream (twin/rig/stream.py, issue 34 item 2): ``stream`` sends a log
in the documented message format, ``follow`` runs the twin in step with it.

Checked: over loopback UDP the follower's twin equals the twin driven offline by the same
samples as the module doc says (the command of sample k-1 held up to sample k), bit for bit;
under a constant command it equals ``replay`` of the log at every sample (1.1e-16 measured: the
two time grids round differently; tolerance 4e-16); bad datagrams and
samples out of time order are dropped and counted, an unknown column in the first sample is a
one-line error, and the CLI pair works end to end. The lags are reported, not timed here
(docs/performance.md measures them: a 1 kHz stream on this machine).
"""

from __future__ import annotations

import json
import socket
import threading
from pathlib import Path

import numpy as np
import pytest

from twin import scenario
from twin.core.errors import ConfigError
from twin.physics.plant import Plant
from twin.rig import log as rig_log
from twin.rig import stream

SETS = ["fidelity=full", "load.kind=constant", "load.force_N=5000", "duration_s=3"]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def follow_in_thread(url: str, scn: scenario.Scenario, send: object) -> stream.Follow:
    """Start a follower, call ``send()`` once it listens, return what it followed."""
    ready, result, errors = threading.Event(), [], []

    def run() -> None:
        try:
            result.append(stream.follow(url, scn, timeout_s=5.0, ready=ready.set))
        except Exception as err:          # handed to the test
            errors.append(err)
            ready.set()
    th = threading.Thread(target=run)
    th.start()
    assert ready.wait(30.0)
    if not errors:
        send()                                            # type: ignore[operator]
    th.join(60.0)
    if errors:
        raise errors[0]
    return result[0]


def a_log(n_cmd: np.ndarray, t: np.ndarray) -> rig_log.RigLog:
    scn = scenario.load("simple-sine", SETS)
    return rig_log.synthesize(scn, t, n_cmd, noise={"x": 1e-6, "p_a": 2e4, "p_b": 2e4})


def test_the_follower_is_the_twin_driven_by_the_samples() -> None:
    t = np.arange(0.0, 0.5, 1e-3)
    lg = a_log(3.0 * np.sin(2 * np.pi * 2.0 * t), t)
    scn = scenario.load("simple-sine", SETS)
    url = f"udp://127.0.0.1:{free_port()}"
    out = follow_in_thread(url, scn, lambda: stream.stream(lg, url, speed=5.0))
    assert len(out.t) == len(t) and out.dropped == 0
    # offline: the same plant, the same start, the command of sample k-1 held to sample k
    plant = Plant(scn.true_plant, None, scn.dt_s)
    ch = lg.channels
    plant.reset(x0=float(ch["x"][0]), load0=5000.0, p_a0=float(ch["p_a"][0]),
                p_b0=float(ch["p_b"][0]))
    x = [plant.outputs(5000.0)[0]]
    for k in range(1, len(t)):
        plant.advance(float(ch["n_cmd"][k - 1]), 5000.0, int(round(1e-3 / scn.dt_s)))
        x.append(plant.outputs(5000.0)[0])
    assert np.array_equal(np.array(out.twin["x"]), np.array(x))
    s = out.summary()
    assert s["samples"] == len(t) and 0.0 <= s["lag_median_s"] <= s["lag_max_s"]
    assert s["residuals"]["x"]["rms"] < 5e-6                # the log's 1 um noise, and the hold


def test_under_a_constant_command_the_follower_is_the_replay() -> None:
    t = np.arange(0.0, 0.4, 1e-3)
    lg = rig_log.RigLog("constant", t, {"n_cmd": np.full(len(t), 2.0)})
    scn = scenario.load("simple-sine", SETS)
    url = f"udp://127.0.0.1:{free_port()}"
    out = follow_in_thread(url, scn, lambda: stream.stream(lg, url, speed=5.0))
    replayed, _ = rig_log.replay(lg, scn, "speed")
    assert out.measured == {}                              # nothing measured to compare
    inside = np.array(out.t) <= replayed.t[-1] + 1e-12    # the replay's rows end a step early
    assert inside.sum() == len(t) - 1
    for ch in ("x", "p_a", "p_b", "n"):
        want = np.interp(np.array(out.t)[inside], replayed.t, replayed[ch])
        got = np.array(out.twin[ch])[inside]       # (interp at t_k = k*1e-3 vs k*1e-4 rows)
        assert np.max(np.abs(got - want)) <= 4e-16 * np.max(np.abs(want)), ch


def test_bad_datagrams_are_dropped_and_a_bad_first_sample_refused() -> None:
    scn = scenario.load("simple-sine", SETS)
    url = f"udp://127.0.0.1:{free_port()}"
    host, port = stream.address(url)

    def send(datagrams: list[bytes]) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for d in datagrams:
                s.sendto(d, (host, port))
    good = [json.dumps({"t_s": 0.001 * k, "n_cmd_rpm": 60.0}).encode() for k in range(5)]
    bad = [b"\xff not json", b"[1, 2]", json.dumps({"t_s": 0.001, "n_cmd_rpm": 60.0}).encode(),
           json.dumps({"t_s": 0.01, "n_cmd_rpm": "fast"}).encode(),
           json.dumps({"t_s": 0.02, "n_cmd_rpm": float("nan")}).encode()]
    out = follow_in_thread(url, scn, lambda: send(good[:3] + bad + good[3:] +
                                                  [json.dumps(stream.END).encode()]))
    assert len(out.t) == 5 and out.dropped == 5        # t = 3, 4 ms follow t = 2 ms
    with pytest.raises(ConfigError, match=r"n_cmd_furlongs"):
        follow_in_thread(url, scn, lambda: send([json.dumps(
            {"t_s": 0.0, "n_cmd_furlongs": 1.0}).encode()]))
    with pytest.raises(ConfigError, match=r"udp://HOST:PORT"):
        stream.address("tcp://127.0.0.1:9870")
    with pytest.raises(ConfigError, match=r"--speed"):
        stream.stream(rig_log.RigLog("x", np.array([0.0, 1.0]), {"n": np.zeros(2)}), url, -1.0)


def test_the_command_line_pair(tmp_path: Path) -> None:
    from twin.cli.main import main
    t = np.arange(0.0, 0.3, 1e-3)
    path = tmp_path / "log.csv"
    rig_log.write_csv(a_log(2.0 + 0.0 * t, t), path)
    url = f"udp://127.0.0.1:{free_port()}"
    json_path = tmp_path / "follow.json"
    code: list[int] = []
    th = threading.Thread(target=lambda: code.append(main(
        ["follow", url, "simple-sine", "--timeout", "5", "--json", str(json_path)]
        + [a for s in SETS for a in ("--set", s)])))
    th.start()
    import time
    port = f":{stream.address(url)[1]:04X} "
    for _ in range(300):              # until it listens (Linux: its port in /proc/net/udp)
        if port in Path("/proc/net/udp").read_text():
            break
        time.sleep(0.1)
    assert main(["stream", str(path), "--to", url, "--speed", "5"]) == 0
    th.join(60.0)
    assert code == [0]
    summary = json.loads(json_path.read_text())
    assert summary["samples"] == len(t) and summary["dropped"] == 0
    assert main(["stream", str(path), "--to", "udp://nowhere"]) == 2


def test_the_follower_estimates_online_as_the_estimator_does() -> None:
    """``follow(..., estimate=Settings())``: the leakage estimates per sample are the online
    estimator's on the same samples (twin/rig/online.py), bit for bit."""
    from twin.rig import online
    scn = scenario.load("simple-sine", ["fidelity=full", "x0_m=0.2"])
    t = np.arange(0.0, 1.0, 1e-3)
    lg = online.drifting_log(scn, t, 0.5 * np.sin(np.pi * t), np.full(len(t), 1.5),
                             load_N=8000.0, hold_m=0.2)
    url = f"udp://127.0.0.1:{free_port()}"
    ready, result = threading.Event(), []
    th = threading.Thread(target=lambda: result.append(stream.follow(
        url, scn, 5.0, ready.set, estimate=online.Settings())))
    th.start()
    assert ready.wait(30.0)
    stream.stream(lg, url, speed=2.0)
    th.join(60.0)
    out = result[0]
    assert len(out.t) == len(t) and out.dropped == 0
    from twin.scenario import assembly
    plant = assembly.build(scn, controller=False).plant
    ch = lg.channels
    plant.reset(x0=float(ch["x"][0]), load0=8000.0, p_a0=float(ch["p_a"][0]),
                p_b0=float(ch["p_b"][0]))
    est = online.Estimator(plant)
    est.start()
    want = []
    for k in range(len(t)):
        if k:
            est.predict(float(ch["n_cmd"][k - 1]), 8000.0, 10)
        est.update({n: float(ch[n][k]) for n in ch}, float(t[k]))
        want.append(est.multiple("A"))
    assert out.leakage["A"] == want
    assert out.summary()["leakage_final"]["A"]["low"] > 1.0      # 1.5x seen within 1 s


def test_a_followed_stream_is_recorded_as_it_arrives(tmp_path: Path) -> None:
    """``follow --rrd`` (twin/record/following.py): the measured and twin channels, the
    leakage bands with --estimate and the alarm event are in the file, the batches adding up
    to every sample."""
    from rerun.chunk import RrdReader

    from twin.record.following import PANELS, FollowRecording
    from twin.rig import online
    scn = scenario.load("simple-sine", ["fidelity=full", "x0_m=0.2"])
    t = np.arange(0.0, 1.5, 1e-3)
    lg = online.drifting_log(scn, t, 0.5 * np.sin(np.pi * t), np.interp(t, [0, 0.3, 1.5],
                                                                         [1, 1, 4]),
                             load_N=8000.0, hold_m=0.2)
    url = f"udp://127.0.0.1:{free_port()}"
    path = tmp_path / "follow.rrd"
    rec = FollowRecording("test", str(path), None)
    ready, result = threading.Event(), []
    th = threading.Thread(target=lambda: result.append(stream.follow(
        url, scn, 5.0, ready.set, estimate=online.Settings(), recording=rec)))
    th.start()
    assert ready.wait(30.0)
    stream.stream(lg, url, speed=2.0)
    th.join(60.0)
    out = result[0]
    assert rec.sent == len(out.t) == len(t) and out.alarms and rec.events == 1
    paths = {str(ch.entity_path) for ch in RrdReader(str(path)).stream()}
    assert {f"/{p}" for p in PANELS} | {"/follow/events"} <= paths
