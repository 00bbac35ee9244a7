"""Moved to :mod:`twin.simulation.runner`; this alias keeps ``from twin.runner import simulate,
Result`` working for existing code."""

from twin.simulation.runner import Result, simulate

__all__ = ["Result", "simulate"]
