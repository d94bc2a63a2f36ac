"""The faults experiment: each fault against a live TMKT session of two real processes.

``plan`` (names, settings), ``live`` (the session's processes and feedback watch),
``injections`` (each fault's procedure), ``verdict`` and ``dataset_check`` (judging what the
slave recorded), ``report`` (``report.json``, markdown, figures), ``run`` (the experiment).
See ``docs/faults.md`` for the design and the measurements.
"""

from telerehab.experiments.faults.plan import (
    FAULTS,
    SETTLE_S,
    FaultName,
    FaultRunError,
    FaultsConfig,
    Injection,
    ScheduledFault,
    injection,
    parse_faults,
)
from telerehab.experiments.faults.report import report_markdown
from telerehab.experiments.faults.run import run_fault, run_faults

__all__ = [
    "FAULTS",
    "SETTLE_S",
    "FaultName",
    "FaultRunError",
    "FaultsConfig",
    "Injection",
    "ScheduledFault",
    "injection",
    "parse_faults",
    "report_markdown",
    "run_fault",
    "run_faults",
]
