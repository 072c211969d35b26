"""What a run leaves behind: the HDF5 log, summary.json, metrics, plots and videos."""

from twin.records.log import LOG_COLUMNS, RunRecorder, check_writable, read_log, write_summary
from twin.records.metrics import (
    pulse_metrics,
    step_metrics,
    tendon_energy_j,
    tracking_metrics,
    wrap_deg,
)

__all__ = [
    "LOG_COLUMNS",
    "RunRecorder",
    "check_writable",
    "read_log",
    "write_summary",
    "pulse_metrics",
    "step_metrics",
    "tendon_energy_j",
    "tracking_metrics",
    "wrap_deg",
]
