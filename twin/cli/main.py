"""The ``ddh-twin`` command line: run, paper, sweep, tune, analyze (frequency, energy),
replay, list; ``ddh-twin COMMAND --help`` for each (docs/usage.md "Command line").

Exit codes: 0 done, 2 bad input (one line naming what was wrong and what is allowed),
3 the simulation diverged (one line with the time), 130 interrupted (a sweep says how to resume).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, ClassVar, NoReturn

from twin import scenario
from twin.cli import recording
from twin.cli.analysis import add_analysis_commands
from twin.core import files
from twin.core.errors import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    ConfigError,
    DivergenceError,
    SweepInterruptedError,
)
from twin.experiments import paper
from twin.experiments.tune import GENERATIONS, SEEDS_PER_CASE
from twin.scenario import assembly


class _Parser(argparse.ArgumentParser):
    #: the command's words (``analyze energy``), set by main: where to look for what is allowed
    words: ClassVar[list[str]] = []

    def error(self, message: str) -> NoReturn:   # one line, exit 2 (argparse's own code)
        if message.startswith("unrecognized arguments") and self.words:
            message += (f"; allowed: the flags ddh-twin {' '.join(self.words)} --help lists "
                        "(each command takes only its own)")
        self.exit(EXIT_BAD_INPUT, f"ddh-twin: error: {message}\n")


def _fmt(key: str, value: float) -> str:
    import math
    if isinstance(value, float) and math.isnan(value):
        return f"{key}: n/a (not defined for this run, e.g. shorter than the settling time)"
    if key.endswith("_Pa"):
        return f"{key[:-3]} [bar]: {value / 1e5:.3f}"
    if key.endswith("_m") and "error" in key:
        return f"{key[:-2]} [mm]: {value * 1e3:.6f}"
    if key.endswith("_m"):
        return f"{key[:-2]} [mm]: {value * 1e3:.3f}"
    return f"{key}: {value:.6g}"


def _record(path: Path | None, result: Any, scn: Any, args: argparse.Namespace, *,
            diverged: str | None = None,
            diverged_at_s: float | None = None) -> None:
    from twin import record
    if path is not None:
        record.write_scenario_run(path, result, scn, series_hz=args.series_hz,
                                  scene_hz=args.scene_hz, diverged=diverged,
                                  diverged_at_s=diverged_at_s)
    if args.spawn or args.connect:
        record.write_scenario_run("live", result, scn, series_hz=args.series_hz,
                                  scene_hz=args.scene_hz, diverged=diverged,
                                  diverged_at_s=diverged_at_s,
                                  sink=record.live_sink(args.spawn, args.connect),
                                  stream=getattr(args, "live_stream", None))


class _Counter:
    """``label: k / n runs`` on stderr while ``ddh-twin paper`` runs (a terminal only)."""

    def __init__(self, label: str) -> None:
        self.label, self.on = label, sys.stderr.isatty()

    def __call__(self, done: int, total: int) -> None:
        if self.on:
            end = "\n" if done >= total else ""
            sys.stderr.write(f"\r  {self.label}: {done} / {total} runs{end}")
            sys.stderr.flush()


class _Progress:
    """A progress line on stderr while a run simulates (a terminal only; at most 5 a second)."""

    def __init__(self, duration_s: float) -> None:
        self.duration_s, self.last = duration_s, 0.0
        self.on = sys.stderr.isatty()

    def __call__(self, done: int, total: int) -> None:
        import time
        now = time.monotonic()
        if not self.on or (now - self.last < 0.2 and done < total):
            return
        self.last = now
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r  simulating: {done / total * self.duration_s:.2f} / "
                         f"{self.duration_s:g} s{end}")
        sys.stderr.flush()


def cmd_run(args: argparse.Namespace) -> int:
    sets = list(args.set or [])
    if args.controller is not None and any(s.split("=", 1)[0].strip() in ("controller",
                                                                           "controller.kind")
                                           for s in sets):
        raise ConfigError("--controller: given with --set controller.kind; allowed: one of the "
                          "two")
    if args.controller is not None:
        from twin.control import CONTROLLERS
        from twin.control.plugins import kind_of
        args.controller = kind_of(args.controller, "--controller")
        if args.controller not in CONTROLLERS:
            raise ConfigError(f"--controller: got {args.controller!r}; allowed: "
                              f"{', '.join(CONTROLLERS)}, or a user's FILE.py:CLASS, "
                              "module:CLASS or ddh_twin.controllers entry point")
    if args.json:
        files.check_writable(Path(args.json), "--json")
    if args.rows:
        from twin.record.rowfile import check_path
        files.check_writable(check_path(args.rows), "--rows")
    recording.check(args, args.json)
    _check_rate(args.series_hz, "--series-hz")
    _check_rate(args.scene_hz, "--scene-hz")
    if args.tuned:
        sets.append("controller.tuned=true")
    scn = scenario.load(args.scenario, sets, controller=args.controller, sensing=args.sensing)
    rrd = Path(args.rrd) if args.rrd else None
    recorded = rrd is not None or args.spawn or args.connect
    if args.rows and (args.spawn or args.connect or rrd is not None):
        raise ConfigError("--rows: given with a recording (--rrd, --spawn, --connect); "
                          "allowed: one of the two (a recording draws the rows it holds)")
    if not recorded and not args.rows and scn.record_every is None:
        # only the metrics are wanted: few rows held
        from dataclasses import replace

        from twin.simulation.metrics import METRICS_RECORD_EVERY
        scn = replace(scn, record_every=max(scn.rows_every, METRICS_RECORD_EVERY))
    rows_to = None
    if args.rows:
        from twin.record.rowfile import RowFile
        rows_to = RowFile(args.rows)
    observer = None
    if args.spawn or args.connect:          # stream the series while the run goes
        from twin import record
        observer = args.live_stream = record.live_stream(scn, args.spawn, args.connect,
                                                         args.series_hz)
    try:
        result, metrics = assembly.execute(scn, progress=_Progress(scn.duration_s),
                                           observer=observer, rows_to=rows_to)
    except DivergenceError as err:
        if recorded and err.partial is not None:
            _record(rrd, err.partial, scn, args, diverged=str(err), diverged_at_s=err.time_s)
        if args.json:                    # the run's outcome is a result too: no metrics
            from twin.simulation.metrics import METRIC_KEYS
            files.dump_json(Path(args.json), {"scenario": scn.name, "status": "diverged",
                                              "diverged_at_s": err.time_s, "error": str(err),
                                              "metrics": {k: None for k in METRIC_KEYS}})
        raise
    if recorded:
        _record(rrd, result, scn, args)
    ctl = scn.controller.kind + (paper.TUNED_MARK if scn.controller.tuned else "")
    valve = ", the valve drive" if scn.nominal_plant.circuit.topology == "valve" else ""
    print(f"{scn.name}  ({scn.fidelity} fidelity{valve}, {scn.sensing.preset} sensing, {ctl}, "
          f"{scn.duration_s:g} s at dt = {scn.dt_s:g} s)"
          + (f"  [{ctl}: the committed tuned values of this setting]" if scn.controller.tuned
             else ""))
    if "stability" in result.meta:
        print("  " + result.meta["stability"])
    for k, v in metrics.items():
        print("  " + _fmt(k, v))
    if args.json:
        files.dump_json(Path(args.json), {"scenario": scn.name, "status": "ok",
                                          "diverged_at_s": None, "metrics": metrics})
    if args.rrd:
        print(f"recording written to {args.rrd} (open it with: rerun {args.rrd})")
    if args.rows:
        print(f"{result.meta['rows_written']} rows written to {args.rows} (every "
              f"{scn.rows_every} physics steps, a float64 column per channel in SI)")
    return 0


def _check_rate(value: float, what: str) -> None:
    import math
    if not (math.isfinite(value) and 0.0 < value <= 1e6):
        raise ConfigError(f"{what}: got {value!r}; allowed: a rate in (0, 1e6] Hz")


def cmd_paper(args: argparse.Namespace) -> int:
    out = Path(args.json)
    files.check_writable(out, "--json")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: got {args.workers}; allowed: an integer >= 1")
    workers = args.workers or min(os.cpu_count() or 1, 4)
    rrd_dir = Path(args.rrd_dir) if args.rrd_dir else None
    if rrd_dir is not None:
        files.check_dir(rrd_dir, "--rrd-dir")
        files.check_writable(rrd_dir / "fig5_paper.rrd", "--rrd-dir")
    from twin.control import CONTROLLERS
    from twin.control.plugins import kind_of
    controllers = tuple(kind_of(c.strip(), "--controllers") for c in args.controllers.split(",")
                        if c.strip())
    allowed = [k for k, cfg in CONTROLLERS.items() if cfg.needs_reference]
    bad = [c for c in controllers if c not in allowed]
    if bad or not controllers:
        raise ConfigError(f"--controllers: got {args.controllers!r}; allowed: a comma-separated "
                          f"list of {', '.join(allowed)}")
    fidelities = ("paper", "full") if args.fidelity == "both" else (args.fidelity,)
    sensings = tuple(paper.SENSINGS) if args.sensing == "both" else (args.sensing,)
    results: dict[str, dict[str, Any]] = {}
    for fid in fidelities:
        for sensing in sensings:
            rows_of = controllers + paper.tuned_for(controllers, fid, sensing)
            from twin.physics.sensing import PRESETS
            aligned = ("; the setpoint aligned to the sensors' latency, docs/protocol.md"
                       if PRESETS[sensing].get("delay_samples", 0) else "")
            print(f"\nThe paper's experiments, {fid} fidelity, {sensing} sensing, 20 s each "
                  "(ABSMC: paper gains, nominal initial estimates, free adaptation; baselines: "
                  "their design procedures' gains; kind*: tuned for this setting by ddh-twin "
                  f"tune{aligned}; the paper's cases start on the retracted end stop: the "
                  "benchmark's judged cases keep clear of it, ddh-twin benchmark)")
            traces: dict[tuple[str, str], dict[str, Any]] = {}
            want = rrd_dir is not None and sensing == "ideal"
            # rows at 1 kHz for the figures, else only every 100th (the metrics use every step)
            rows = {"record_every": 10} if want else paper.METRICS_ONLY
            res = paper.run_all(fid, {**paper.SENSINGS[sensing], **rows}, workers=workers,
                                controllers=rows_of,
                                trace_hz=1000.0 if want else None, traces_out=traces,
                                progress=_Counter(f"{fid} fidelity, {sensing} sensing"))
            results[f"{fid}/{sensing}"] = res
            print(paper.table(res))
            print(paper.drive_table(res))
            print(paper.effort_table(res))
            if want and rrd_dir is not None:
                from twin import record
                for fig, cases in paper.FIGURES.items():
                    p = record.write_figure(rrd_dir / f"fig{fig}_{fid}.rrd", fig, cases,
                                            traces, fidelity=fid, controllers=controllers)
                    print(f"figure {fig} ({fid}) written to {p}")
    files.dump_json(out, results)
    print(f"metrics of every run written to {out}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from twin.experiments import sweep
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers: got {args.workers}; allowed: an integer >= 1")
    if args.scheduler is not None:
        _check_address(args.scheduler)
    sw = sweep.load(args.sweep)
    out = Path(args.out) if args.out else Path(f"{sw.name}-results.csv")
    if out.suffix.lower() != ".csv" or out.is_dir() or args.out and args.out.endswith(("/",
                                                                                       "\\")):
        raise ConfigError(f"--out: got {str(out)!r}; allowed: a .csv file (the journal; the "
                          "Parquet table is written beside it)")
    if not out.exists():
        files.check_writable(out, "--out")
    if args.rrd_dir:
        files.check_dir(Path(args.rrd_dir), "--rrd-dir")
    workers = args.workers or (os.cpu_count() or 1)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{workers} worker(s)"
    print(f"sweep {sw.name}: {len(sw.runs)} runs on {where}; results appended to {out}")
    rows = sweep.execute(sw, out, workers=workers, scheduler=args.scheduler, resume=args.resume,
                         rrd_dir=args.rrd_dir)
    failed = sum(r["status"] != "ok" for r in rows)
    print(f"done: {len(rows)} runs, {failed} not ok; table also in {out.with_suffix('.parquet')}")
    print(sweep.summary(sw, rows))
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """Tune a controller for a setting by the one procedure of twin/experiments/tune.py;
    resumable."""
    from twin.experiments import tune
    return tune.command(args)


def cmd_benchmark(args: argparse.Namespace) -> int:
    from twin.experiments import benchmark
    return benchmark.command(args)


def cmd_list(args: argparse.Namespace) -> int:
    from twin.experiments import sweep
    print("scenarios:")
    for name, path in sorted(files.shipped().items()):
        data, _, _ = files.read_toml(path)
        print(f"  {name:26s} {data.get('description', '')}")
    print("sweeps:")
    for name, path in sorted(sweep.shipped().items()):
        data = files.read_toml_file(path, "sweep")
        print(f"  {name:26s} {data.get('description', '')}")
    return 0


def _check_address(address: str) -> None:
    """A Dask scheduler address: tcp://HOST:PORT (or tls://), reachable within 3 s."""
    import socket
    from urllib.parse import urlparse
    u = urlparse(address)
    try:
        port = u.port
    except ValueError:
        port = None
    if u.scheme not in ("tcp", "tls") or not u.hostname or port is None:
        raise ConfigError(f"--scheduler: got {address!r}; allowed: tcp://HOST:PORT, e.g. "
                          "tcp://127.0.0.1:8786")
    try:
        socket.create_connection((u.hostname, port), timeout=3.0).close()
    except OSError as err:
        raise ConfigError(f"--scheduler: nothing answers at {address} ({err.strerror or err}); "
                          "allowed: the address of a running Dask scheduler") from None


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ddh-twin", description="Digital twin of a double-pump DDH actuator.")
    import twin
    p.add_argument("--version", action="version", version=f"ddh-twin {twin.__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run one scenario and print its metrics")
    r.add_argument("scenario", help="a scenario TOML file or the name of a shipped one")
    from twin.control import CONTROLLERS
    r.add_argument("--controller", help="replace the scenario's controller by this kind with its "
                   f"defaults ({', '.join(CONTROLLERS)}, or a user's FILE.py:CLASS, "
                   "module:CLASS or ddh_twin.controllers entry point)")
    from twin.physics.sensing import PRESETS
    r.add_argument("--sensing", choices=tuple(PRESETS),
                   help="start the scenario's [sensing] from this preset "
                        "(twin.physics.sensing.PRESETS)")
    r.add_argument("--tuned", action="store_true",
                   help="the committed tuned values of the run's setting (controller.tuned)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set load.kind=F1 (repeatable)")
    r.add_argument("--json", help="also write the metrics to this JSON file")
    r.add_argument("--rows", metavar="FILE.parquet",
                   help="write the run's rows (every record_every-th step, default 1 kHz) to "
                        "this .parquet (or .npy) file block by block instead of holding them")
    recording.add_flags(r)
    r.add_argument("--series-hz", type=float, default=1000.0,
                   help="sample rate of the recorded time series (default 1000)")
    r.add_argument("--scene-hz", type=float, default=50.0,
                   help="sample rate of the recorded 3D scene (default 50)")
    r.set_defaults(func=cmd_run)
    pp = sub.add_parser("paper", help="run the paper's six cases with ABSMC and three "
                        "baselines; print tables")
    pp.add_argument("--fidelity", choices=("paper", "full", "both"), default="both")
    pp.add_argument("--sensing", choices=(*PRESETS, "both"), default="both",
                    help="ideal (the paper's) or realistic sensing "
                        "(twin.physics.sensing.PRESETS), or both")
    pp.add_argument("--workers", type=int, help="threads (default: the cores, at most 4)")
    pp.add_argument("--controllers", default=",".join(paper.CONTROLLERS),
                    help="comma-separated controller kinds (default: %(default)s; any "
                         "registered in twin.control.CONTROLLERS)")
    pp.add_argument("--json", default="paper-results.json", help="metrics file to write")
    pp.add_argument("--rrd-dir", help="write one recording per paper figure (5-8) here")
    pp.set_defaults(func=cmd_paper)
    sw = sub.add_parser("sweep", help="run a grid or Monte-Carlo sweep of scenarios")
    sw.add_argument("sweep", help="a sweep TOML file or the name of a shipped one")
    sw.add_argument("--workers", type=int, help="local worker threads (default: all cores)")
    sw.add_argument("--scheduler", help="address of a Dask scheduler, e.g. tcp://127.0.0.1:8786")
    sw.add_argument("--out", help="results CSV (default: <sweep>-results.csv); Parquet beside it")
    sw.add_argument("--resume", action="store_true", help="continue an interrupted sweep")
    sw.add_argument("--rrd-dir", help="also write a recording of every run here")
    sw.set_defaults(func=cmd_sweep)
    tu = sub.add_parser("tune", help="tune a controller for a fidelity and sensing by the one "
                        "procedure (twin/experiments/tune.py)")
    tu.add_argument("kind", help="the controller kind (absmc, pid, p-ff, pi-ad, adrc, or a "
                    "user's FILE.py:CLASS)")
    tu.add_argument("--fidelity", default="paper",
                    help="paper | full | full-valve (the valve drive) (default paper)")
    tu.add_argument("--sensing", default="ideal", help="a sensor preset (default ideal)")
    tu.add_argument("--generations", type=int, default=GENERATIONS,
                    help=f"generations of the search, the same for every controller (default "
                    f"{GENERATIONS})")
    tu.add_argument("--seed", type=int, default=0, help="the optimiser's seed (default 0)")
    tu.add_argument("--seeds-per-case", type=int, default=SEEDS_PER_CASE, metavar="K",
                    help="run each training case under K noise seeds with noisy sensing, the "
                    f"worst of them counting (default {SEEDS_PER_CASE}, the protocol's)")
    tu.add_argument("--option", action="append", metavar="KEY=VALUE",
                    help="fix a structural option for the search and keep it with the tuned "
                    "values (e.g. switching=boundary-layer, projection=true); repeatable; "
                    "without it every structural variant the kind declares is searched and "
                    "the best kept")
    tu.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="threads (default: the cores)")
    tu.add_argument("--journal", help="the resumable journal (default tune-KIND-F-S.jsonl)")
    tu.add_argument("--out", default="tuned.json",
                    help="the tuned file to write or merge into (default tuned.json)")
    tu.set_defaults(func=cmd_tune)
    bm = sub.add_parser("benchmark", help="judge controllers by the protocol "
                        "(docs/protocol.md): judged, end-stop and held-out cases, a scorecard "
                        "each")
    bm.add_argument("controllers", nargs="*", help="kinds (default: absmc pid p-ff pi-ad adrc) "
                    "or a user's FILE.py:CLASS, module:CLASS, entry point")
    bm.add_argument("--setting", action="append", help="FIDELITY/SENSING, repeatable "
                    "(default: paper/ideal paper/realistic full/ideal full/realistic)")
    bm.add_argument("--families", help="comma-separated case families (default: all: judged, "
                    "end-stop, loads, mid-stroke, long, monte-carlo, latency, sample-rate, noise)")
    bm.add_argument("--seeds", type=int, default=3,
                    help="noise seeds per case where the sensing is noisy (default 3)")
    bm.add_argument("--tuned", help="a tuned file (ddh-twin tune --out) instead of the "
                    "committed twin/control/tuned.json")
    bm.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="threads (default: the cores)")
    bm.add_argument("--json", help="write every run and the scorecards here")
    bm.add_argument("--png", help="write the picture here (needs matplotlib)")
    bm.set_defaults(func=cmd_benchmark)
    add_analysis_commands(sub)          # analyze, replay, calibrate (twin/cli/analysis.py)
    ls = sub.add_parser("list", help="list the shipped scenarios")
    ls.set_defaults(func=cmd_list)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv:                          # a bare ddh-twin: the usage, as a bad input
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    _Parser.words = [w for w in argv[:2] if not w.startswith("-")][:2] if argv and \
        argv[0] == "analyze" else [w for w in argv[:1] if not w.startswith("-")]
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as err:
        print(f"ddh-twin: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except DivergenceError as err:
        print(f"ddh-twin: {err}", file=sys.stderr)
        return EXIT_DIVERGED
    except KeyboardInterrupt:
        print("ddh-twin: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SweepInterruptedError as err:     # says how to resume
        print(f"ddh-twin: {err}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:                  # the reader went away (ddh-twin ... | head)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())   # no second error when Python flushes stdout
        return 0


if __name__ == "__main__":
    sys.exit(main())
