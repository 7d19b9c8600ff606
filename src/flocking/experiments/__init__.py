"""Experiment sweeps: a robust, resumable task engine and comparison statistics.

The engine (:func:`run_tasks`) is generic over a task function
``fn(payload: dict) -> dict``; it does not import the simulation.
"""

from flocking.experiments.executor import ExecutorError, Task, TaskFn, run_tasks
from flocking.experiments.progress import ProgressBar, ProgressUpdate, format_duration
from flocking.experiments.stats import (
    compare_paired,
    format_number,
    mean_ci,
    paired_ratio_ci,
    success_rate,
    summarize,
    summary_markdown,
)
from flocking.experiments.store import RunStore

__all__ = [
    "ExecutorError",
    "ProgressBar",
    "ProgressUpdate",
    "RunStore",
    "Task",
    "TaskFn",
    "compare_paired",
    "format_duration",
    "format_number",
    "mean_ci",
    "paired_ratio_ci",
    "run_tasks",
    "success_rate",
    "summarize",
    "summary_markdown",
]
