"""Experiment sweeps: a robust, resumable task engine and comparison statistics.

The engine (:func:`run_tasks`) is generic over a task function
``fn(payload: dict) -> dict``; it does not import the simulation. Names are imported on first
use, so that ``flocking --help`` and the command line's refusals stay quick.
"""

from importlib import import_module

_WHERE = {
    "ExecutorError": "executor",
    "Task": "executor",
    "TaskFn": "executor",
    "run_tasks": "executor",
    "ProgressBar": "progress",
    "ProgressUpdate": "progress",
    "format_duration": "progress",
    "compare_paired": "stats",
    "format_number": "stats",
    "mean_ci": "stats",
    "paired_ratio_ci": "stats",
    "success_rate": "stats",
    "summarize": "stats",
    "summary_markdown": "stats",
    "RunStore": "store",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(import_module(f"flocking.experiments.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'flocking.experiments' has no attribute {name!r}")
