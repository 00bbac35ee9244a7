"""The recording flags every command that records takes, through one helper: ``--rrd``
(alias ``--save``) writes a rerun file, ``--spawn`` starts a viewer, ``--connect URL`` sends to
a running one. Checked before any simulation starts, so a missing viewer, display or
unreachable address is one line and exit 2, not a traceback after the run (or a hang)."""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import sys
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from twin.core import files
from twin.core.errors import ConfigError

#: How long ``--connect`` waits for the viewer's port to answer [s].
CONNECT_TIMEOUT_S = 2.0
#: The URL forms ``--connect`` takes.
URL_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")


class _OnePath(argparse.Action):
    """``--rrd`` and ``--save`` name one file: a second, different one is an error."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        before = getattr(namespace, self.dest, None)
        if before is not None and before != values:
            parser.error(f"{option_string} {values}: the recording is already {before}; "
                         "allowed: one --rrd/--save file")
        setattr(namespace, self.dest, values)


def add_flags(p: Any, what: str = "the run") -> None:
    """--rrd/--save, --spawn and --connect on a command's parser."""
    p.add_argument("--rrd", "--save", dest="rrd", action=_OnePath, metavar="FILE.rrd",
                   help=f"also write a rerun recording (.rrd) of {what}")
    p.add_argument("--spawn", action="store_true",
                   help=f"send the recording of {what} to a new rerun viewer (needs a display)")
    p.add_argument("--connect", metavar="URL",
                   help="send the recording to the running viewer at this gRPC URL, e.g. "
                        "rerun+http://127.0.0.1:9876/proxy")


def check(args: argparse.Namespace, json_path: str | None = None) -> None:
    """The recording flags checked: a writable file that is not the JSON's, a viewer that can
    start (its executable and a display) or a URL that answers."""
    if args.rrd:
        if args.rrd.endswith(("/", "\\")) or Path(args.rrd).is_dir():
            raise ConfigError(f"--rrd: got {args.rrd!r}, a folder; allowed: a file path, e.g. "
                              "run.rrd")
        if json_path and Path(json_path).resolve() == Path(args.rrd).resolve():
            raise ConfigError(f"--json and --rrd: both {json_path}; allowed: two different "
                              "files")
        files.check_writable(Path(args.rrd), "--rrd")
    if args.spawn and args.connect is not None:
        raise ConfigError("--spawn and --connect: allowed: one viewer")
    if args.spawn:
        check_spawn()
    if args.connect is not None:
        check_connect(args.connect)


def viewer_executable() -> str | None:
    """The rerun viewer: on PATH, or beside this Python (a virtual environment not activated)."""
    found = shutil.which("rerun")
    if found:
        return found
    here = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    return str(here) if here.is_file() else None


def check_spawn() -> None:
    exe = viewer_executable()
    if exe is None:
        raise ConfigError("--spawn: no rerun viewer executable found (PATH, or beside "
                          f"{sys.executable}); allowed: --rrd FILE, or install rerun-sdk")
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        raise ConfigError("--spawn: no display (neither DISPLAY nor WAYLAND_DISPLAY is set); "
                          "allowed: --rrd FILE and open it elsewhere, or --connect URL")
    folder = str(Path(exe).parent)
    if folder not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = folder + os.pathsep + os.environ.get("PATH", "")   # rerun's spawn


def check_connect(url: str) -> None:
    if not url.startswith(URL_SCHEMES):
        raise ConfigError(f"--connect: got {url!r}; allowed: a viewer's gRPC URL, e.g. "
                          "rerun+http://127.0.0.1:9876/proxy")
    u = urlparse(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    try:
        port = u.port or (443 if u.scheme == "https" else 9876)
    except ValueError:
        raise ConfigError(f"--connect: got {url!r}, a bad port; allowed: "
                          "rerun+http://HOST:PORT/proxy") from None
    if not u.hostname:
        raise ConfigError(f"--connect: got {url!r}, no host; allowed: "
                          "rerun+http://HOST:PORT/proxy")
    try:
        socket.create_connection((u.hostname, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise ConfigError(f"--connect: no viewer answers at {url} ({err.strerror or err}); "
                          "allowed: the URL of a running viewer (start one with: rerun), or "
                          "--rrd FILE") from None


def targets(args: argparse.Namespace) -> list[tuple[str, Any]]:
    """Where the recording goes: (path, None) for --rrd, ("live", sink) for a viewer."""
    out: list[tuple[str, Any]] = []
    if args.rrd:
        out.append((args.rrd, None))
    if args.spawn or args.connect:
        from twin import record
        out.append(("live", record.live_sink(args.spawn, args.connect)))
    return out
