"""A single planning thread with a bounded queue (ROS-free, so it is testable on its own).

The node's callbacks hand plans to :class:`PlanWorker`; a full queue is refused at once
(``Busy``) instead of making a client wait forever. Every accepted job is answered: its
result, or the exception it raised, is delivered to whoever waits on it.
"""
from __future__ import annotations

import ctypes
import queue
import threading
from typing import Any, Callable, Optional

# glibc's malloc_trim, where the process has it (Linux); None elsewhere
_MALLOC_TRIM = getattr(ctypes.CDLL(None), "malloc_trim", None)


def release_freed_memory() -> None:
    """Hand the heap memory a finished plan freed back to the system (``malloc_trim``): without
    it the heap keeps the peak of every plan shape seen so far.  Nothing where there is none."""
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


class Busy(Exception):
    """The queue is full."""


class Job:
    def __init__(self, fn: Callable[["Job"], Any], holds_slot: bool = True):
        self._fn = fn
        self.holds_slot = holds_slot  # False: a task between plans, outside the queue limit
        self._done = threading.Event()
        self._result: Any = None
        self._error: Optional[BaseException] = None
        self.cancel_requested = threading.Event()

    def run(self) -> None:
        try:
            self._result = self._fn(self)
        except BaseException as exc:  # delivered to the waiter, never lost
            self._error = exc
        finally:
            self._done.set()

    def wait(self, timeout: Optional[float] = None) -> Any:
        """The job's result; re-raises its exception; TimeoutError if it is not done in time."""
        if not self._done.wait(timeout):
            raise TimeoutError
        if self._error is not None:
            raise self._error
        return self._result

    def fail(self, exc: BaseException) -> None:
        self._error = exc
        self._done.set()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def cancel(self) -> None:
        self.cancel_requested.set()


class JobSlot:
    """Where a request's job arrives once it is queued (``append``, as ``job_box``); a cancel made
    before it arrives reaches it on arrival."""

    def __init__(self):
        self._lock = threading.Lock()
        self._job: Optional[Job] = None
        self._canceled = False

    def append(self, job: Job) -> None:
        with self._lock:
            self._job, canceled = job, self._canceled
        if canceled:
            job.cancel()

    @property
    def canceled(self) -> bool:
        return self._canceled

    def cancel(self) -> None:
        with self._lock:
            self._canceled, job = True, self._job
        if job is not None:
            job.cancel()


class PlanWorker:
    """Runs jobs one at a time on a daemon thread; at most ``max_queue`` wait behind the running one."""

    def __init__(self, max_queue: int = 4, name: str = "gmd_planner_worker"):
        if max_queue < 0:
            raise ValueError(f"max_queue must be >= 0, got {max_queue}")
        self._queue: "queue.Queue[Optional[Job]]" = queue.Queue()
        self._max_queue = max_queue
        self._slots = threading.BoundedSemaphore(max_queue + 1)  # waiting + running
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._stopped = False
        self._current: Optional[Job] = None  # the running job (cancelled by shutdown)
        self._submit_lock = threading.Lock()  # no job slips in behind shutdown's end marker
        self._thread.start()

    def submit(self, fn: Callable[[Job], Any]) -> Job:
        with self._submit_lock:
            if self._stopped:
                raise Busy("the planner is shutting down")
            if not self._slots.acquire(blocking=False):
                raise Busy(f"the planner is busy ({self._max_queue + 1} requests in progress or queued)")
            job = Job(fn)
            self._queue.put(job)
        return job

    def has_room(self) -> bool:
        """Whether a submit now would be accepted (a hint: another caller may take the slot)."""
        with self._submit_lock:
            if self._stopped or not self._slots.acquire(blocking=False):
                return False
            self._slots.release()
            return True

    def idle(self) -> bool:
        """Whether no job runs or waits now."""
        return self._current is None and self._queue.empty()

    def run_between(self, fn: Callable[[Job], Any]) -> Job:
        """Run ``fn`` on the worker thread after the jobs already queued, before any later one
        (never during a plan); it does not count against ``max_queue``."""
        with self._submit_lock:
            if self._stopped:
                raise Busy("the planner is shutting down")
            job = Job(fn, holds_slot=False)
            self._queue.put(job)
        return job

    def _loop(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            self._current = job
            try:
                if self._stopped:  # shut down while it waited: answered, not run
                    job.fail(Busy("the planner shut down before this request ran"))
                else:
                    job.run()
            finally:
                self._current = None
                if job.holds_slot:
                    self._slots.release()
            if job.holds_slot:  # after a plan, before the next: its freed memory goes back
                release_freed_memory()

    def shutdown(self, timeout: float = 5.0, cancel_running: bool = True) -> None:
        """Stop after the running job; jobs still queued are answered with Busy.

        ``cancel_running``: also request the running job's cancellation (``Job.cancel``), so a
        long plan does not hold up a shutdown (SIGINT) for its whole duration."""
        with self._submit_lock:
            self._stopped = True
            current = self._current
            if cancel_running and current is not None:
                current.cancel()
            while True:
                try:
                    job = self._queue.get_nowait()
                except queue.Empty:
                    break
                if job is not None:
                    job.fail(Busy("the planner shut down before this request ran"))
            self._queue.put(None)
        self._thread.join(timeout)
