"""Snakemake's scheduler, kept from multiplying its own wake-ups (the Snakefile calls
``bound_scheduler_wakeups`` in the main snakemake process).

Snakemake 9's job scheduler ends every scheduling pass by starting a timer that wakes it
again after the job rate limit's timespan (``--max-jobs-per-timespan``, default 1 s).
A pass woken by that timer starts the next one, so each pass that a finished job starts
adds a chain of wake-ups that never ends: after n finished jobs the scheduler re-runs job
selection about n times per timespan, and each pass stats the inputs of every ready job.
On this study (about 290 jobs, 2 cores) the main snakemake process took 20-40 % of a core that
the jobs needed (measured from /proc while it ran), and the timers, not being daemon
threads, held its exit back by up to a timespan.

One pending wake-up does what all of them did: when it fires the pass re-runs selection
for every ready job. So a new one starts only when none is pending that fires as soon,
and as a daemon thread. Job selection itself, and what it selects, are Snakemake's.
"""

from __future__ import annotations

import threading
import time
from typing import Any

_MARK = "_exoadapt_bounded"


def bound_scheduler_wakeups(scheduler_class: Any = None) -> bool:
    """Replace ``_schedule_reevalutation`` (Snakemake's spelling) of ``scheduler_class``
    (default: snakemake's ``JobScheduler``) by one that keeps at most one wake-up pending.
    Returns False, changing nothing, when the class has no such method (another
    Snakemake) or was bounded already."""
    if scheduler_class is None:
        from snakemake.scheduling.job_scheduler import JobScheduler as scheduler_class
    original = getattr(scheduler_class, "_schedule_reevalutation", None)
    if original is None or getattr(original, _MARK, False):
        return False

    def schedule_reevaluation(self: Any, delay: float) -> None:
        due = time.monotonic() + delay
        pending = getattr(self, "_exoadapt_wakeup", None)
        if pending is not None and pending[0].is_alive() and pending[1] <= due:
            return  # a wake-up at least as early is on its way
        timer = threading.Timer(delay, self._open_jobs.release)
        timer.daemon = True  # never holds the finished workflow's exit
        self._exoadapt_wakeup = (timer, due)
        timer.start()

    setattr(schedule_reevaluation, _MARK, True)
    scheduler_class._schedule_reevalutation = schedule_reevaluation
    return True
