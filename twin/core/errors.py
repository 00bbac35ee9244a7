"""The twin's exceptions: each message names what was wrong and what is allowed."""

from __future__ import annotations

from typing import Any


class TwinError(Exception):
    """Base class of every error the twin raises on purpose."""


class ConfigError(TwinError, ValueError):
    """A parameter, scenario key or command-line value is invalid.

    The message names the parameter and the allowed range; the CLI prints it on one line, exit 2.
    """


class DivergenceError(TwinError):
    """The simulation left the physically possible region (non-finite or absurd state).

    ``time_s`` is the simulation time at which it was detected; ``partial`` (when set by the runner)
    is the result recorded up to that time.
    """

    def __init__(self, time_s: float, what: str) -> None:
        super().__init__(f"simulation diverged at t = {time_s:.6f} s: {what}")
        self.time_s = time_s
        self.what = what
        self.partial: Any = None            # a twin.simulation.runner.Result, set by the runner


class SweepInterruptedError(TwinError):
    """A sweep stopped by the user; its results file holds every finished run."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"sweep interrupted: {done} of {total} runs done; continue with --resume")
        self.done, self.total = done, total


#: The command line's exit codes (twin/cli/main.py; the tuner's resumable interruption uses the
#: last).
EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 2, 3, 130
