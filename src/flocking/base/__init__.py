"""The ground floor: errors, atomic files, output folders, the clock, threads' faults, the
version.

Nothing here imports any other floor of the package."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "FlockingError": "flocking.base.errors",
    "UsageError": "flocking.base.errors",
    "error_line": "flocking.base.errors",
    "one_line": "flocking.base.errors",
    "warn": "flocking.base.errors",
    "ThreadFault": "flocking.base.errors",
    "Faults": "flocking.base.faults",
    "atomic_write": "flocking.base.atomic",
    "write_bytes": "flocking.base.atomic",
    "write_text": "flocking.base.atomic",
    "remove_stale_temporaries": "flocking.base.atomic",
    "check_out_dir": "flocking.base.outdir",
    "check_out_file": "flocking.base.outdir",
    "folder_lock": "flocking.base.outdir",
    "writing_folder": "flocking.base.outdir",
    "__version__": "flocking.base.version",
    "Clock": "flocking.base.clock",
    "WallClock": "flocking.base.clock",
    "LockstepClock": "flocking.base.clock",
    "ClockDeadlock": "flocking.base.clock",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
