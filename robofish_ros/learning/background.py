"""Validation in a second process: training goes on while a checkpoint is scored.

A validation (100-odd episodes of the task's protocols, twice under the selection rule) takes seconds
in which a one-process run learns nothing. :class:`BackgroundValidator` runs the validations in one
child process (spawned, one numba and one torch thread, so the run's own thread keeps its core), in
the order they were asked for. It changes when a score is *known*, never what it is: the child
builds the same validators from the same ``make_validator(task, seed, cfg)`` and scores a copy of
the checkpoint's actor, so a run with it selects the same checkpoints, bit for bit, as one without.

The child ignores SIGINT (Ctrl-C reaches the whole process group; the trainer decides what a signal
stops) and dies with its parent. A child that fails or dies leaves the trainer to validate in its own
process from then on (:class:`BackgroundFailed`).
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import traceback
from collections import deque

from ..files.procs import die_with_parent, environ_set

#: the child's validators, one per draw (made once, in the child)
_VALIDATORS: list = []


class BackgroundFailed(RuntimeError):
    """The child could not score a checkpoint (it raised, or it died); the message says which and why."""


def _serve(jobs, results, parent: int, make_validator, task: str, seeds: list[int], cfg, extra: dict) -> None:
    """The child: make the validators, then answer ``(job, draw, policy)`` with ``(job, "ok", result)`` or
    ``(job, "error", traceback)`` until a None arrives."""
    die_with_parent(signal.SIGKILL, parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        _VALIDATORS[:] = [make_validator(task, s, cfg, **extra) for s in seeds]
    except Exception:
        results.put((None, "error", traceback.format_exc()))
        return
    while True:
        msg = jobs.get()
        if msg is None:
            return
        job, draw, policy = msg
        try:
            results.put((job, "ok", _VALIDATORS[draw](policy)))
        except Exception:
            results.put((job, "error", traceback.format_exc()))


class BackgroundValidator:
    """``submit(policy, draw)`` queues a validation (``draw``: index into ``seeds``) and returns its job
    number at once (a queue's feeder thread hands the checkpoint over: a policy of ~70 KB would block a
    bare pipe while the child is busy); ``result(job)`` waits for that job's result. Jobs are answered in
    the order submitted."""

    def __init__(self, make_validator, task: str, seeds: list[int], cfg, extra: dict | None = None):
        ctx = multiprocessing.get_context("spawn")
        self.jobs, self.results_q = ctx.Queue(), ctx.Queue()
        with environ_set({"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}):
            self.proc = ctx.Process(target=_serve, name="robofish-validation", daemon=True,
                                    args=(self.jobs, self.results_q, os.getpid(), make_validator, task, list(seeds),
                                          cfg, dict(extra or {})))
            self.proc.start()
        self.next_job = 0
        self.results: dict[int, tuple[str, object]] = {}
        self.waiting: deque[int] = deque()

    def submit(self, policy, draw: int) -> int:
        if not self.proc.is_alive():
            raise BackgroundFailed(f"the validation process died (exit code {self.proc.exitcode})")
        job, self.next_job = self.next_job, self.next_job + 1
        self.jobs.put((job, draw, policy))
        self.waiting.append(job)
        return job

    def ready(self, job: int) -> bool:
        """Whether ``job``'s result has arrived (reads what has, without waiting)."""
        while job not in self.results and self._read(0.0):
            pass
        return job in self.results

    def result(self, job: int):
        while job not in self.results:
            if not self._read(1.0) and not self.proc.is_alive() and not self._read(0.1):
                raise BackgroundFailed(f"the validation process died (exit code {self.proc.exitcode})")
        status, value = self.results.pop(job)
        if status != "ok":
            raise BackgroundFailed(f"the validation process failed:\n{value}")
        return value

    def _read(self, timeout: float) -> bool:
        """Take one result off the queue (waiting up to ``timeout`` s); False when none came."""
        try:
            job, status, value = self.results_q.get(timeout=timeout) if timeout > 0 else self.results_q.get_nowait()
        except queue.Empty:
            return False
        if job is None:  # the child could not make its validators: every waiting job fails with it
            for j in self.waiting:
                self.results[j] = (status, value)
            self.waiting.clear()
            return True
        self.results[job] = (status, value)
        if job in self.waiting:
            self.waiting.remove(job)
        return True

    def close(self, wait: bool = True) -> None:
        """Stop the child: with ``wait`` and nothing left unanswered, once it has read the end of its
        queue; else (jobs nobody needs any more) at once."""
        if self.proc.is_alive() and wait and not self.waiting:
            self.jobs.put(None)
            self.proc.join(30.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(5.0)
        for q in (self.jobs, self.results_q):  # what is left in them is not needed: never wait to flush it
            q.cancel_join_thread()
            q.close()
