"""What a study worker runs: one case, under a wall-clock limit, always returning an outcome.

:func:`run_case` never raises for a failed case: an exception becomes an ``error`` outcome with the
reason, and so does a case over its time limit. The limit is enforced inside the worker: with
``SIGALRM`` (``setitimer``) when the case runs in a process's main thread (process pool, serial), or by
raising :class:`CaseTimeout` asynchronously in the running thread otherwise (Dask runs tasks in
threads). Both interrupt Python code, which is where the CMC loop spends its time between short
MuJoCo/OSQP calls; a hang inside one C call is the parent's to handle (it kills the process pool).
"""

from __future__ import annotations

import ctypes
import os
import signal
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from fingerexo_cli.config.trial import TrialSpec
from fingerexo_cli.names import SeriesMode
from fingerexo_cli.sim.trial import run_trial

DECIMATION = 10
TEST_SLEEP_ENV = "FINGEREXO_TEST_SLEEP_S"     # tests only: seconds of busy waiting before each case


class CaseTimeout(BaseException):
    """Raised inside a case over its time limit. A BaseException, so that the ``except Exception``
    guards inside the trial do not turn it into a numerical failure and carry on."""


@dataclass(frozen=True)
class CaseTask:
    """Everything a worker needs for one case (picklable)."""

    case_id: str
    trial: TrialSpec
    source: str
    series: SeriesMode = SeriesMode.DECIMATED
    time_limit_s: float = 60.0


@dataclass
class CaseOutcome:
    """A finished case: metrics (with status and reason), its series (possibly none) and the wall time
    of the whole case in the worker (build, CMC, metrics, series)."""

    case_id: str
    metrics: dict
    series: dict[str, np.ndarray] = field(default_factory=dict)
    attrs: dict[str, list[str]] = field(default_factory=dict)
    case_wall_s: float = float("nan")


def error_outcome(case_id: str, reason: str, case_wall_s: float = float("nan")) -> CaseOutcome:
    return CaseOutcome(case_id=case_id, metrics={"status": "error", "reason": reason}, case_wall_s=case_wall_s)


def describe_exception(exc: BaseException) -> str:
    """``Type: message (file:line)`` of the innermost frame, on one line."""
    where = ""
    frames = traceback.extract_tb(exc.__traceback__)
    if frames:
        last = frames[-1]
        where = f" ({os.path.basename(last.filename)}:{last.lineno})"
    text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    return text[:400] + where


def decimate(series: dict[str, np.ndarray], step: int = DECIMATION) -> dict[str, np.ndarray]:
    """Every ``step``-th sample (first axis is time) of each array; the one-row end state (``final_*``) kept."""
    return {key: value if key.startswith("final_") else np.ascontiguousarray(value[::step])
            for key, value in series.items()}


def _sigalrm_limit(seconds: float):
    def on_alarm(signum, frame):
        raise CaseTimeout()

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _thread_limit(seconds: float):
    """Raise :class:`CaseTimeout` in this thread after ``seconds`` (delivered at the next bytecode)."""
    ident = ctypes.c_ulong(threading.get_ident())
    lock = threading.Lock()
    state = {"done": False, "fired": False}

    def fire():
        with lock:
            if not state["done"]:
                state["fired"] = True
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ident, ctypes.py_object(CaseTimeout))

    timer = threading.Timer(seconds, fire)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        with lock:
            state["done"] = True
            if state["fired"]:      # fired but perhaps not yet delivered: clear it, report the timeout
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ident, None)
        if state["fired"]:
            raise CaseTimeout()


@contextmanager
def time_limit(seconds: float):
    """Raise :class:`CaseTimeout` in the body after ``seconds`` of wall time."""
    in_main = threading.current_thread() is threading.main_thread()
    if in_main and hasattr(signal, "setitimer"):
        yield from _sigalrm_limit(seconds)
    else:
        yield from _thread_limit(seconds)


def _test_delay() -> None:
    """Tests only (``FINGEREXO_TEST_SLEEP_S``): stand in for a slow or hung case with interruptible
    waiting in small steps."""
    seconds = float(os.environ.get(TEST_SLEEP_ENV) or 0.0)
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        time.sleep(0.01)


def run_case(task: CaseTask) -> CaseOutcome:
    """Run one case; never raises for the case's own failures (they are ``error`` outcomes)."""
    start = time.perf_counter()
    try:
        with time_limit(task.time_limit_s):
            if TEST_SLEEP_ENV in os.environ:
                _test_delay()
            result = run_trial(task.trial, source=task.source, want_series=task.series != SeriesMode.NONE)
    except CaseTimeout:
        return error_outcome(task.case_id, f"time limit of {task.time_limit_s:g} s exceeded",
                             time.perf_counter() - start)
    except Exception as exc:   # input errors found only at run time, and crashes: a row, not a dead sweep
        return error_outcome(task.case_id, describe_exception(exc), time.perf_counter() - start)
    series = result.series
    if task.series == SeriesMode.DECIMATED:
        series = decimate(series)
    return CaseOutcome(case_id=task.case_id, metrics=result.metrics, series=series, attrs=result.attrs,
                       case_wall_s=time.perf_counter() - start)


def warm_up() -> None:
    """Run a tiny trial of the default model so that what the trial code imports or sets up on first
    use is done before the first case's clock starts (best effort: any failure is ignored)."""
    try:
        run_trial(TrialSpec.model_validate({"trajectory": {"duration_s": 0.02}}), source="warm-up")
    except Exception:   # noqa: BLE001 - the cases themselves will report any real problem
        pass


PARENT_POLL_S = 0.5


def _exit_when_gone(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:     # a pid of another user: ours has gone and the pid was reused
            os._exit(1)


def watch_parent(parent_pid: int | None) -> None:
    """A worker ends within PARENT_POLL_S of the process that started the pool, however that one died
    (SIGKILL included): a daemon thread polls it, so no worker is left orphaned."""
    if parent_pid:
        threading.Thread(target=_exit_when_gone, args=(parent_pid,), daemon=True, name="watch-parent").start()


def init_job_worker(parent_pid: int | None = None) -> None:
    """Initializer of the batch layer's job pool: Ctrl-C is the parent's to handle; end with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_parent(parent_pid)


def init_worker(parent_pid: int | None = None) -> None:
    """Process-pool initializer: Ctrl-C is the parent's to handle (it cancels and flushes); end with the
    parent; warm up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_parent(parent_pid)
    warm_up()
