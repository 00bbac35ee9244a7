"""The command line's analysis and export commands: ``analyze`` (frequency, energy),
``replay``, ``calibrate`` and ``export-fmu`` (twin/cli/main.py registers them; each body lives
beside what it works on)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from twin import scenario
from twin.cli import recording
from twin.core import files
from twin.core.errors import ConfigError


def _scenario_of(args: argparse.Namespace) -> None:
    """replay and calibrate take the scenario positionally, as every command does, or as
    ``--scenario`` (kept as an alias): exactly one of the two."""
    flag = args.scenario_flag
    if args.scenario is None and flag is None:
        what = "SOURCE" if args.command == "follow" else "LOG"
        raise ConfigError(f"{args.command}: no scenario; allowed: {args.command} {what} "
                          "SCENARIO (a TOML file or a shipped name)")
    if args.scenario is not None and flag is not None and flag != args.scenario:
        raise ConfigError(f"--scenario {flag}: the scenario is also given as {args.scenario}; "
                          "allowed: one of the two")
    args.scenario = args.scenario if args.scenario is not None else flag


def cmd_replay(args: argparse.Namespace) -> int:
    """The twin replayed against a measured log (twin/rig/log.py)."""
    from twin.rig import log as rig_log
    _scenario_of(args)
    mapping = dict(files.parse_assignment(m, "--map") for m in args.map)
    log = rig_log.read(args.log, {k: str(v) for k, v in mapping.items()})
    scn = scenario.load(args.scenario, args.set)
    if args.json:
        files.check_writable(Path(args.json), "--json")
    recording.check(args, args.json)
    result, residuals = rig_log.replay(log, scn, args.drive)
    print(rig_log.report(residuals))
    from twin import record
    span = round(float(result.t[-1]) / scn.dt_s) * scn.dt_s          # the log's own time span
    shown = scenario.with_changes(scn, {"duration_s": max(span, scn.dt_s)})
    for path, sink in recording.targets(args):
        record.write_scenario_run(path, result, shown, sink=sink)
        if sink is None:
            print(f"recording (rig's log beside the twin) written to {path}")
    if args.json:
        files.dump_json(Path(args.json), {r.channel: {"rms": r.rms, "max_abs": r.max_abs,
                                                      "unit": r.unit} for r in residuals})
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    """frequency: the twin linearised at rest (twin/analysis/loop.py); energy: a run's energy per
    component (twin/analysis/energy_report.py)."""
    from twin.analysis import energy_report, loop_design
    recording.check(args, args.json)
    args.recordings = recording.targets(args)
    print((energy_report if args.what == "energy" else loop_design).command(args))
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """The twin's plant keys fitted to a measured log (twin/rig/calibrate.py)."""
    from twin.rig import calibrate_report
    _scenario_of(args)
    print(calibrate_report.command(args))
    return 0


def cmd_export_fmu(args: argparse.Namespace) -> int:
    """The scenario's plant as an FMI 2.0 co-simulation FMU (twin/interfaces/fmu.py)."""
    from twin.interfaces import fmu
    print(fmu.command(args))
    return 0


def cmd_fmu_env(args: argparse.Namespace) -> int:
    """The environment a C/C++ master needs for the FMU (twin/interfaces/fmu.py)."""
    from twin.interfaces import fmu
    print(fmu.env_command(args))
    return 0


def cmd_stream(args: argparse.Namespace) -> int:
    """A log played as a live stream (twin/rig/stream.py)."""
    from twin.rig import log as rig_log
    from twin.rig import stream
    stream.address(args.to)
    mapping = dict(files.parse_assignment(m, "--map") for m in args.map)
    log = rig_log.read(args.log, {k: str(v) for k, v in mapping.items()})
    sent = stream.stream(log, args.to, args.speed)
    print(f"streamed {sent['samples']:.0f} samples ({sent['span_s']:.4g} s of log) to "
          f"{args.to} in {sent['wall_s']:.4g} s; latest sample {1e3 * sent['max_late_s']:.3g} "
          "ms behind its time")
    return 0


def cmd_follow(args: argparse.Namespace) -> int:
    """The twin in step with a live stream (twin/rig/stream.py)."""
    from twin.rig import stream
    _scenario_of(args)
    stream.address(args.source)
    if args.json:
        files.check_writable(Path(args.json), "--json")
    recording.check(args, args.json)
    scn = scenario.load(args.scenario, args.set)
    print(f"following {args.source} with {scn.name} (until its end message or "
          f"{args.timeout:g} s of silence) ...", flush=True)
    settings = None
    if args.estimate:
        from twin.rig.online import Settings
        if not (args.alarm > 1.0):
            raise ConfigError(f"--alarm: got {args.alarm!r}; allowed: a multiple > 1")
        settings = Settings(alarm_multiple=args.alarm)
    rec = None
    where = recording.targets(args)
    if where:
        from twin.record.following import FollowRecording
        rec = FollowRecording(scn.name, next((p for p, s in where if s is None), None),
                              next((s for _, s in where if s is not None), None))
    out = stream.follow(args.source, scn, args.timeout, estimate=settings, recording=rec)
    print(out.report())
    if args.rrd:
        print(f"recording written to {args.rrd}")
    if args.json:
        files.dump_json(Path(args.json), out.summary())
    return 0


def cmd_compare_drives(args: argparse.Namespace) -> int:
    """The DDH against the valve drive (twin/experiments/compare_drives.py)."""
    from twin.experiments import compare_drives
    print(compare_drives.command(args))
    return 0


def add_analysis_commands(sub: Any) -> None:
    """The parsers of analyze, replay, calibrate and export-fmu."""
    an = sub.add_parser("analyze", help="frequency: the plant linearised at rest (natural "
                        "frequency, damping, Bode table); energy: a run's energy per component")
    what = an.add_subparsers(dest="what", required=True, metavar="frequency|energy",
                             parser_class=type(an))
    fr = what.add_parser("frequency", help="the plant linearised at rest: natural frequency, "
                         "damping, Bode table, a controller's loop")
    fr.add_argument("scenario", help="a scenario TOML file or the name of a shipped one")
    fr.add_argument("--at", action="append", help="a position in m (x=0.2 or 0.2; repeatable; "
                    "default: a quarter, half and three quarters of the stroke)")
    fr.add_argument("--load", type=float, help="load at rest [N] (default 0)")
    fr.add_argument("--output", choices=["x", "v", "p_a", "p_b", "p_l", "x_spool"],
                    help="the Bode output (default x)")
    fr.add_argument("--controller", help="also the loop of pid, p-ff, pi-ad or adrc")
    fr.add_argument("--tuned", action="store_true", help="the controller's tuned values")
    fr.add_argument("--design", action="store_true", help="--controller p-ff|pi-ad designed by "
                    "its procedure on this plant")
    fr.add_argument("--json", help="the numbers as JSON into this file: per position the rest "
                    "point, f_n, zeta, analytic f_n, Bode rows; the loop's margins")
    fr.add_argument("--png", help="the Bode plots as a picture (extra plots)")
    recording.add_flags(fr, "the Bode plots")
    fr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    fr.set_defaults(func=cmd_analyze)
    en = what.add_parser("energy", help="a run's energy per component, closing to round-off")
    en.add_argument("scenario", help="a scenario TOML file or the name of a shipped one")
    en.add_argument("--controller", help="run this controller kind")
    en.add_argument("--tuned", action="store_true", help="the controller's tuned values")
    en.add_argument("--cycles", action="store_true", help="every cycle's balance too")
    en.add_argument("--json", help="the balance as JSON into this file")
    en.add_argument("--png", help="the energy bars as a picture (extra plots)")
    recording.add_flags(en, "the run with its power per component")
    en.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    en.set_defaults(func=cmd_analyze)
    rp = sub.add_parser("replay", help="drive the twin as a measured log says and show where it "
                        "disagrees (residual per channel)")
    _log_arguments(rp)
    rp.add_argument("--json", help="also write the residuals to this JSON file")
    recording.add_flags(rp, "the log beside the twin")
    rp.set_defaults(func=cmd_replay)
    ca = sub.add_parser("calibrate", help="fit plant keys to a measured log: estimates with 95 %% "
                        "intervals, what the log cannot identify, the calibrated scenario")
    _log_arguments(ca)
    ca.add_argument("--fit", action="append", required=True, metavar="KEY[,KEY...]",
                    help="plant keys to fit, e.g. plant.fluid.bulk_modulus_Pa")
    ca.add_argument("--bounds", action="append", default=[], metavar="KEY=LO:HI",
                    help="a fitted key's bounds (default: 1/10 to 10 x its start)")
    ca.add_argument("--train", metavar="T0:T1", help="training window [s from the log's "
                    "start] (default: the first 70 %%)")
    ca.add_argument("--validate", metavar="T0:T1", help="held-out window (default: the rest)")
    ca.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="threads for each Jacobian's runs (default: the cores)")
    ca.add_argument("--keep-start", action="store_true", help="take the start pressures from "
                    "the log (default: fit them too, as nuisance keys)")
    ca.add_argument("--out", help="write the calibrated scenario to this TOML file")
    ca.set_defaults(func=cmd_calibrate)
    ex = sub.add_parser("export-fmu", help="the scenario's plant as an FMI 2.0 co-simulation "
                        "FMU (inputs: speed command, load; extra fmu)")
    ex.add_argument("scenario", help="a scenario TOML file or the name of a shipped one")
    ex.add_argument("out", help="the FMU file to write (NAME.fmu)")
    ex.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ex.set_defaults(func=cmd_export_fmu)
    fe = sub.add_parser("fmu-env", help="what a C/C++ FMI master needs to run the FMU in its "
                        "own process (export lines for a shell; --exec runs a command in it)")
    fe.add_argument("--exec", dest="exec_cmd", nargs=argparse.REMAINDER, metavar="COMMAND",
                    help="run COMMAND [ARGS ...] in that environment (the rest of the line)")
    fe.set_defaults(func=cmd_fmu_env)
    st = sub.add_parser("stream", help="play a rig log as a live UDP stream of samples "
                        "(twin/rig/stream.py: the message format)")
    st.add_argument("log", help="a CSV or Parquet log (docs/usage.md: the log format)")
    st.add_argument("--to", required=True, metavar="URL", help="udp://HOST:PORT")
    st.add_argument("--speed", type=float, default=1.0,
                    help="times real time (default 1; 0: as fast as it can send)")
    st.add_argument("--map", action="append", default=[], metavar="THEIRS=OURS")
    st.set_defaults(func=cmd_stream)
    fo = sub.add_parser("follow", help="run the twin in step with a live stream of a drive's "
                        "measurements; report its residuals and lag")
    fo.add_argument("source", metavar="SOURCE", help="udp://HOST:PORT to listen at")
    fo.add_argument("scenario", nargs="?", help="the scenario whose plant follows (a TOML "
                    "file or the name of a shipped one)")
    fo.add_argument("--scenario", dest="scenario_flag", metavar="SCENARIO",
                    help="the same, as a flag")
    fo.add_argument("--timeout", type=float, default=10.0,
                    help="stop after this many seconds without a sample (default 10)")
    fo.add_argument("--estimate", action="store_true", help="estimate the state and both "
                    "pumps' leakage online (an EKF on the twin's step, twin/rig/online.py)")
    fo.add_argument("--alarm", type=float, default=2.0, help="with --estimate: raise an alarm "
                    "when a pump's leakage exceeds this multiple of its calibrated value "
                    "(its 95 %% lower bound, for 0.1 s; default 2)")
    fo.add_argument("--json", help="the summary (lags, residuals) as JSON into this file")
    recording.add_flags(fo, "the followed stream (sent as it arrives)")
    fo.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    fo.set_defaults(func=cmd_follow)
    cd = sub.add_parser("compare-drives", help="the DDH against the valve-controlled drive on "
                        "the same cylinder, load and cycle: tracking, effort, energy per "
                        "component (twin/experiments/compare_drives.py)")
    cd.add_argument("scenario", help="a DDH scenario TOML file or the name of a shipped one")
    cd.add_argument("--controller", help="the DDH's controller kind (default: the scenario's)")
    cd.add_argument("--valve-controller", default="pi-ad",
                    help="the valve drives' kind when the DDH's is absmc (default pi-ad)")
    cd.add_argument("--sensing", choices=("ideal", "realistic"), help="a sensing preset")
    cd.add_argument("--tuned", action="store_true", help="each drive's committed tuned values "
                    "(settings full and full-valve)")
    cd.add_argument("--json", help="every drive's numbers as JSON into this file")
    cd.add_argument("--png", help="the energy bars as a picture (extra plots)")
    cd.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    cd.set_defaults(func=cmd_compare_drives)


def _log_arguments(p: Any) -> None:
    p.add_argument("log", help="a CSV or Parquet log (docs/usage.md: the log format)")
    p.add_argument("scenario", nargs="?", help="the scenario whose plant is replayed (a TOML "
                   "file or the name of a shipped one)")
    p.add_argument("--scenario", dest="scenario_flag", metavar="SCENARIO",
                   help="the same, as a flag (the form before 0.2)")
    p.add_argument("--drive", default="speed", choices=["speed", "reference"])
    p.add_argument("--map", action="append", default=[], metavar="THEIRS=OURS")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
