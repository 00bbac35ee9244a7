"""Scenarios: the file format and its typed form (format.py), the one way to change one
(:func:`with_changes`), the writer that round-trips (writer.py), the Monte-Carlo plant sampler
(montecarlo.py) and the one build path from a scenario to a run (assembly.py).

``twin.scenario.load``, ``parse``, ``with_changes``, ``write`` and ``Scenario`` are the public
face."""

from twin.scenario.format import (
    SECTIONS,
    TOP_KEYS,
    Scenario,
    flatten,
    load,
    parse,
    set_deferred,
    with_changes,
)
from twin.scenario.writer import write

__all__ = ["SECTIONS", "TOP_KEYS", "Scenario", "flatten", "load", "parse", "set_deferred",
           "with_changes", "write"]
