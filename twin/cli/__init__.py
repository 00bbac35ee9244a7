"""The ``ddh-twin`` command: main.py holds the parser and the run, paper, sweep, tune and list
commands; analysis.py the analyze, replay, calibrate and export-fmu commands."""

from twin.cli.main import main

__all__ = ["main"]
