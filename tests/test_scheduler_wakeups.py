"""Snakemake's scheduler keeps at most one wake-up pending (exoadapt.scheduler_wakeups)."""

from __future__ import annotations

import threading
import time

from exoadapt.scheduler_wakeups import bound_scheduler_wakeups


class _Scheduler:
    """The part of Snakemake's JobScheduler the wake-ups touch: a semaphore its loop waits
    on, and the method that arms a timer to release it."""

    def __init__(self) -> None:
        self._open_jobs = threading.Semaphore(0)

    def _schedule_reevalutation(self, delay: float) -> None:
        threading.Timer(delay, lambda: self._open_jobs.release()).start()


def _releases(scheduler: _Scheduler, wait_s: float) -> int:
    time.sleep(wait_s)
    count = 0
    while scheduler._open_jobs.acquire(blocking=False):
        count += 1
    return count


def test_unbounded_every_pass_arms_another_wakeup():
    scheduler = _Scheduler()
    for _ in range(20):  # twenty passes, as after twenty finished jobs
        scheduler._schedule_reevalutation(0.05)
    assert _releases(scheduler, 0.3) == 20


def test_bounded_one_wakeup_stands_for_all_and_never_holds_the_exit():
    class Bounded(_Scheduler):
        pass

    assert bound_scheduler_wakeups(Bounded)
    assert not bound_scheduler_wakeups(Bounded)  # once is enough
    scheduler = Bounded()
    for _ in range(20):
        scheduler._schedule_reevalutation(0.05)
    timer, _ = scheduler._exoadapt_wakeup
    assert timer.daemon
    assert _releases(scheduler, 0.3) == 1
    # After it fired, the next pass arms a new one; a sooner one than pending is armed too.
    scheduler._schedule_reevalutation(5.0)
    scheduler._schedule_reevalutation(0.05)
    assert _releases(scheduler, 0.3) == 1
    scheduler._exoadapt_wakeup[0].cancel()


def test_snakemakes_scheduler_is_the_one_bounded():
    from snakemake.scheduling.job_scheduler import JobScheduler

    bound_scheduler_wakeups()  # as the Snakefile does; a second call changes nothing
    assert getattr(JobScheduler._schedule_reevalutation, "_exoadapt_bounded", False)
    assert not bound_scheduler_wakeups()
