"""rerun recordings of a result: 3D scene, time series, events, metadata and a blueprint.

The recorder observes a finished :class:`twin.simulation.runner.Result` (or the partial result of a
diverged run) and never steers a simulation: every sample is decimated from the result's arrays and
sent with ``send_columns`` on a ``sim_time`` timeline in seconds. Data is SI inside the twin; the
series are converted to display units here, at the edge, and the unit is in each series name.

Entity layout (see :data:`SERIES`):
  /world/...               MJCF geometry, body poses, oil columns coloured by pressure, load arrow,
                           rotor turning with the motor angle, the pressure colour scale
  /signals/...             position, error, pressures, motor speed/torque/power, flows, load
  /controller/...          controller internals (ABSMC: s, u, errors, every estimate with its
                           nominal value)
  /events                  text logs: valves opening/closing, end stops, saturation, eq. 31,
                           divergence
  /meta                    static run metadata
"""

from __future__ import annotations

from twin.record.events import EVENT_MERGE_S, events
from twin.record.figures import controller_colour, write_figure
from twin.record.layout import (
    LABEL_GAP_PT,
    RUN_PLOT_PT,
    WINDOW_PT,
    axis_range,
    blueprint,
    legend_box,
    legend_layout,
    legend_size,
    panel_paths,
    run_grid,
    run_time_range,
)
from twin.record.series import (
    ESTIMATE_COLOR,
    NOMINAL_COLOR,
    SERIES_COLORS,
    TRUE_COLOR,
    channel_values,
    controller_panels,
    error_unit,
    pressure_colors,
    pressure_scale_bar,
    series_colors,
    series_for,
    stride_for,
    values,
)
from twin.record.writing import (
    LiveStream,
    live_sink,
    live_stream,
    scenario_metadata,
    scenario_model,
    write,
    write_scenario_run,
)

__all__ = [
    "ESTIMATE_COLOR", "EVENT_MERGE_S", "LABEL_GAP_PT", "NOMINAL_COLOR", "RUN_PLOT_PT",
    "SERIES_COLORS", "TRUE_COLOR", "WINDOW_PT", "LiveStream", "axis_range", "blueprint",
    "channel_values", "controller_colour", "controller_panels", "error_unit", "events",
    "legend_box", "legend_layout", "legend_size", "live_sink", "live_stream", "panel_paths",
    "pressure_colors", "pressure_scale_bar", "run_grid", "run_time_range", "scenario_metadata",
    "scenario_model", "series_colors", "series_for", "stride_for", "values", "write",
    "write_figure", "write_scenario_run",
]
