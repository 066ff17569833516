"""Where a study's cases run: in this process (serial), a process pool, or Dask; and the loop that
keeps each one busy, turns every failure into an outcome, and stops cleanly when asked.

Every runner returns ``concurrent.futures.Future`` objects of :class:`~fingerexo_cli.batch.worker.CaseOutcome`
and keeps at most ``capacity`` cases in flight (one per worker, so "in flight" means "running" and a
dead or hung worker can be traced to its cases).

* :class:`SerialRunner` runs each case on submit, in this process.
* :class:`ProcessRunner`: ``ProcessPoolExecutor`` (forkserver where available, else spawn); a worker
  that dies breaks the pool: the pool is restarted and the cases it was running are retried once,
  then recorded as ``error`` rows. A case still running ``HANG_GRACE_S`` past its time limit (a hang
  inside C code that the in-worker limit cannot interrupt) gets the pool killed and an ``error`` row.
* :class:`DaskRunner`: ``distributed.Client`` on a new ``LocalCluster`` (one thread per worker
  process) or on an existing scheduler; Dask itself retries tasks of workers that die.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
import uuid
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Protocol

from fingerexo_cli.batch.stop import ctrl_c_deferred
from fingerexo_cli.batch.worker import (CaseOutcome, CaseTask, describe_exception, error_outcome, init_job_worker,
                                        init_worker, run_case, warm_up)
from fingerexo_cli.errors import SpecError
from fingerexo_cli.names import ExecutorKind

EXECUTORS = tuple(ExecutorKind)
WORKER_DIED = "worker process died"      # reason prefix of rows that --resume runs again
MAX_ATTEMPTS = 2                          # a case whose worker dies this often is an error row
HANG_GRACE_S = 10.0                       # past the time limit before the parent kills a worker
POLL_S = 0.2


class Runner(Protocol):
    """What :func:`run_tasks` needs of an executor."""

    capacity: int

    def submit(self, task: CaseTask) -> Future: ...
    def is_broken(self, exc: BaseException) -> bool: ...
    def failure_reason(self, exc: BaseException) -> str: ...
    def restart(self) -> None: ...
    def abandon(self, futures: list[Future]) -> bool: ...
    def kill(self) -> None: ...
    def close(self) -> None: ...


def check_executor(executor: str, workers: int | None) -> None:
    """The one check of ``--executor`` and ``--workers`` (every workflow that fans out calls it)."""
    if executor not in EXECUTORS:
        raise SpecError(f"--executor {executor!r}: must be one of {', '.join(EXECUTORS)}")
    if workers is not None and workers < 1:
        raise SpecError(f"--workers {workers}: must be at least 1")


def worker_count(workers: int | None) -> int:
    """``--workers`` or, when not given, every CPU."""
    return workers or os.cpu_count() or 1


class SerialRunner:
    """Each case runs on submit, in this process (its time limit via SIGALRM in the main thread)."""

    capacity = 1

    def submit(self, task: CaseTask) -> Future:
        future: Future = Future()
        future.set_result(run_case(task))
        return future

    def is_broken(self, exc: BaseException) -> bool:
        return False

    def failure_reason(self, exc: BaseException) -> str:
        return describe_exception(exc)

    def restart(self) -> None:
        pass

    def abandon(self, futures: list[Future]) -> bool:
        return False

    def kill(self) -> None:
        pass

    def close(self) -> None:
        pass


def _pool_context():
    """forkserver (workers fork from a server that has imported the trial code once) or spawn; never
    fork from a parent that may hold threads."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["fingerexo_cli.batch.worker", "fingerexo_cli.sim.trial"])
        _start_forkserver_shielded()
        return context
    return multiprocessing.get_context("spawn")


def _start_forkserver_shielded() -> None:
    """Start the forkserver (and multiprocessing's resource tracker) ignoring SIGINT and SIGTERM, a
    disposition a process keeps through exec: Python's forkserver ignores Ctrl-C only once it has imported its
    preloaded modules, so a Ctrl-C to the process group in the first seconds of a sweep killed it
    mid-import, with a traceback, and the command ended as 'Aborted.', exit 1. This process holds SIGINT
    blocked meanwhile (Linux never discards a blocked signal, even one ignored: it is delivered, to the
    handler restored, as the mask is restored). A SIGTERM to the group stops this process as Ctrl-C does
    (the CLI), not the server under it. The workers the server forks ignore both; this process stops
    them (SIGKILL, :func:`kill_pool`), and the server exits when this process closes its pipe."""
    from multiprocessing import forkserver  # lazy: only where the platform has the forkserver start method

    if threading.current_thread() is not threading.main_thread():
        return
    shielded = (signal.SIGINT, signal.SIGTERM)
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, set(shielded))
    handlers = {sig: signal.signal(sig, signal.SIG_IGN) for sig in shielded}
    try:
        forkserver.ensure_running()
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def kill_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued, kill the worker processes and wait for them (their jobs are lost)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.kill()
    for process in processes:
        process.join(timeout=5)
    pool.shutdown(wait=True)


class JobPool:
    """The batch layer's process pool for jobs that are not trial cases (``fingerexo diagnose``'s
    refinement fits): the start method and ``--workers`` rule of the case runners, results in job order.
    One worker (or one job): everything runs in this process. As with any forkserver or spawn pool, a
    script that calls it runs its work under ``if __name__ == "__main__":`` (the workers import it)."""

    def __init__(self, workers: int | None, max_jobs: int):
        check_executor(ExecutorKind.PROCESS, workers)
        self.workers = min(worker_count(workers), max(1, max_jobs))
        self._pool = None
        if self.workers > 1:
            pool = None
            try:
                with ctrl_c_deferred():          # every worker started before a Ctrl-C can land
                    pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=_pool_context(),
                                               initializer=init_job_worker, initargs=(os.getpid(),))
                    for started in [pool.submit(int) for _ in range(self.workers)]:
                        started.result()
            except BaseException:
                # the deferred Ctrl-C lands as the block ends, before any caller holds the pool: a worker
                # may still be unpickling its start-up state (one worker can run both warm-up jobs), and
                # left to the interpreter's exit it fails there, with a traceback, once the pool's
                # semaphores are gone
                if pool is not None:
                    kill_pool(pool)
                raise
            self._pool = pool

    def map(self, fn: Callable, jobs: list) -> list:
        return list(self._pool.map(fn, jobs)) if self._pool else [fn(job) for job in jobs]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def kill(self) -> None:
        """Stop now (Ctrl-C, an error): cancel what is queued and kill the workers; their jobs are lost."""
        if self._pool is not None:
            kill_pool(self._pool)
            self._pool = None

    def __enter__(self) -> "JobPool":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        self.kill() if exc_type is not None else self.close()
        return False


class ProcessRunner:
    """A ``ProcessPoolExecutor`` of ``workers`` processes that can be restarted after a worker dies."""

    def __init__(self, workers: int):
        self.capacity = workers
        self._context = _pool_context()
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.capacity, mp_context=self._context, initializer=init_worker,
                                   initargs=(os.getpid(),))

    def submit(self, task: CaseTask) -> Future:
        return self._pool.submit(run_case, task)

    def is_broken(self, exc: BaseException) -> bool:
        return isinstance(exc, BrokenProcessPool)

    def failure_reason(self, exc: BaseException) -> str:
        return describe_exception(exc)

    def restart(self) -> None:
        """Replace a broken pool; when this returns, every future of the old pool is done."""
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._new_pool()

    def abandon(self, futures: list[Future]) -> bool:
        """Kill the pool (hung cases) and start a new one; the other cases in flight are lost too."""
        self.kill()
        self._pool = self._new_pool()
        return True

    def kill(self) -> None:
        """Stop now: cancel what is queued and kill the worker processes (running cases are lost)."""
        kill_pool(self._pool)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


PROBE_TIMEOUT_S = 5.0
MAX_HANDSHAKE_FRAMES = 1 << 16      # a Dask message's first 8 bytes: its frame count (a handful)


def check_scheduler_address(address: str) -> None:
    """A ``--scheduler`` that is a Dask scheduler, checked before the client is made: the address parses
    (``tcp://HOST:PORT``), something accepts a connection there within 5 s, and over TCP it greets as Dask
    does (both ends send a handshake message at once, whose first 8 bytes count its frames). An HTTP
    server or another service there is one line, not a hang or a client that reads its reply as a
    length (``MemoryError: Unable to allocate 3.07 EiB``)."""
    from distributed.comm.addressing import parse_address, parse_host_port  # lazy: only the dask executor

    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location) if scheme == "tcp" else (None, None)
    except (ValueError, TypeError) as exc:
        raise SpecError(f"--scheduler {address!r}: not a Dask scheduler address (tcp://HOST:PORT): {exc}") from None
    if scheme != "tcp":
        return                                    # tls://, inproc://, ucx://: left to the client
    try:
        with socket.create_connection((host, port), timeout=PROBE_TIMEOUT_S) as sock:
            sock.settimeout(PROBE_TIMEOUT_S)
            greeting = b""
            while len(greeting) < 8:
                chunk = sock.recv(8 - len(greeting))
                if not chunk:
                    break
                greeting += chunk
    except TimeoutError:
        raise SpecError(f"--scheduler {address}: no Dask scheduler answered within {PROBE_TIMEOUT_S:g} s "
                        "(something else is listening there)") from None
    except OSError as exc:
        raise SpecError(f"--scheduler {address}: cannot connect: {exc.strerror or exc}") from None
    if len(greeting) < 8 or int.from_bytes(greeting, "little") > MAX_HANDSHAKE_FRAMES:
        raise SpecError(f"--scheduler {address}: what answers there is not a Dask scheduler "
                        f"(it sent {greeting[:8]!r})")


class DaskRunner:
    """Cases as Dask tasks, on a new local cluster of ``workers`` single-thread processes or on the
    cluster of an existing scheduler (``scheduler`` address)."""

    def __init__(self, workers: int, scheduler: str | None = None):
        try:
            from distributed import Client, LocalCluster  # lazy: ~1 s to import, paid only by the dask executor
        except ImportError:
            raise SpecError("--executor dask: the 'distributed' package is not installed "
                            "(pip install 'dask[distributed]')") from None
        self._cluster = None
        if scheduler:
            check_scheduler_address(scheduler)
            try:
                self._client = Client(scheduler, timeout=10)
            except (OSError, TimeoutError, ValueError) as exc:
                raise SpecError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        else:
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                         dashboard_address=None, silence_logs=logging.ERROR)
            self._client = Client(self._cluster)
            self._client.run(warm_up)
        self.capacity = max(1, sum(self._client.nthreads().values()))
        self._closed = False
        self._futures: dict[Future, object] = {}     # ours -> Dask's, while running
        self._lock = threading.Lock()                   # relay() runs on the client's thread

    def submit(self, task: CaseTask) -> Future:
        dask_future = self._client.submit(run_case, task, pure=False,
                                          key=f"case-{task.case_id}-{uuid.uuid4().hex[:8]}")
        future: Future = Future()
        future.set_running_or_notify_cancel()

        def relay(done):
            try:
                future.set_result(done.result())
            except BaseException as exc:   # noqa: BLE001 - relayed to the parent loop
                future.set_exception(exc)
            with self._lock:
                self._futures.pop(future, None)

        with self._lock:
            self._futures[future] = dask_future
        dask_future.add_done_callback(relay)
        return future

    def is_broken(self, exc: BaseException) -> bool:
        return False

    def failure_reason(self, exc: BaseException) -> str:
        from distributed.scheduler import KilledWorker  # lazy: only the dask executor imports distributed

        if isinstance(exc, KilledWorker):
            return f"{WORKER_DIED}: {describe_exception(exc)}"
        return describe_exception(exc)

    def restart(self) -> None:
        pass

    def abandon(self, futures: list[Future]) -> bool:
        """Cancel hung tasks and restart the workers running them (where the cluster has nannies)."""
        with self._lock:
            mine = [self._futures[f] for f in futures if f in self._futures]
        keys = {f.key for f in mine}
        try:
            processing = self._client.processing()
            busy = [worker for worker, running in processing.items() if keys & set(running)]
        except Exception:   # noqa: BLE001 - best effort
            busy = []
        self._client.cancel(mine)
        if busy:
            try:
                self._client.restart_workers(busy)
            except Exception:   # noqa: BLE001 - best effort: a worker without a nanny stays hung
                pass
        return False

    def kill(self) -> None:
        if self._closed:
            return
        with self._lock:
            running = list(self._futures.values())
        try:
            self._client.cancel(running)
        finally:
            self.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_runner(executor: str, workers: int | None, scheduler: str | None = None) -> Runner:
    check_executor(executor, workers)
    workers = worker_count(workers)
    if executor == ExecutorKind.SERIAL:
        return SerialRunner()
    if executor == ExecutorKind.PROCESS:
        return ProcessRunner(workers)
    return DaskRunner(workers, scheduler)


def run_tasks(runner: Runner, tasks: list[CaseTask], on_outcome: Callable[[CaseOutcome], None],
              stop_requested: Callable[[], bool]) -> bool:
    """Run every task on ``runner``, calling ``on_outcome`` in this thread as each finishes. Returns
    True when all finished, False when stopped (``stop_requested`` or KeyboardInterrupt): then what is
    queued is cancelled, what is running is killed, and those cases get no outcome."""
    queue = deque(tasks)
    inflight: dict[Future, tuple[CaseTask, float]] = {}
    attempts: dict[str, int] = {}

    def settle(future: Future, task: CaseTask, retry: list[CaseTask]) -> None:
        if future.cancelled():
            retry.append(task)
            return
        exc = future.exception()
        if exc is None:
            on_outcome(future.result())
        elif runner.is_broken(exc):
            retry.append(task)
        else:
            on_outcome(error_outcome(task.case_id, runner.failure_reason(exc)))

    def requeue(retry: list[CaseTask], count: bool) -> None:
        for task in reversed(retry):
            if count:
                attempts[task.case_id] = attempts.get(task.case_id, 0) + 1
            if attempts.get(task.case_id, 0) >= MAX_ATTEMPTS:
                on_outcome(error_outcome(task.case_id, f"{WORKER_DIED} while running it "
                                                       f"({attempts[task.case_id]} attempts)"))
            else:
                queue.appendleft(task)

    def drain_all() -> list[CaseTask]:
        retry: list[CaseTask] = []
        for future, (task, _) in list(inflight.items()):
            inflight.pop(future)
            if future.done():
                settle(future, task, retry)
            else:
                retry.append(task)
        return retry

    def refill() -> None:
        while queue and len(inflight) < runner.capacity:
            task = queue.popleft()
            try:
                inflight[runner.submit(task)] = (task, time.monotonic())
            except BrokenProcessPool:
                queue.appendleft(task)
                runner.restart()
                requeue(drain_all(), count=True)

    def broke_pool(future: Future) -> bool:
        return not future.cancelled() and future.exception() is not None and runner.is_broken(future.exception())

    finished = False
    try:
        while queue or inflight:
            if stop_requested():
                return False
            refill()
            if not inflight:
                continue
            done, _ = wait(list(inflight), timeout=POLL_S, return_when=FIRST_COMPLETED)
            if stop_requested():           # keep what finished; failures caused by the same Ctrl-C are not rows
                for future in done:
                    inflight.pop(future)
                    if not future.cancelled() and future.exception() is None:
                        on_outcome(future.result())
                return False
            retry: list[CaseTask] = []
            finished_now = [(future, inflight.pop(future)[0]) for future in done]
            if not any(broke_pool(future) for future, _ in finished_now):
                refill()                   # the freed workers start their next case while this thread writes
            for future, task in finished_now:
                settle(future, task, retry)
            if retry:                      # the pool broke: its other cases are failed by now as well
                runner.restart()
                requeue(retry + drain_all(), count=True)
            now = time.monotonic()
            hung = [f for f, (task, start) in inflight.items()
                    if not f.done() and now - start > task.time_limit_s + HANG_GRACE_S]
            if hung:
                for future in hung:
                    task, _ = inflight.pop(future)
                    on_outcome(error_outcome(task.case_id, f"time limit of {task.time_limit_s:g} s exceeded; "
                                                           "the case did not stop and its worker was killed"))
                if runner.abandon(hung):
                    requeue(drain_all(), count=False)
        finished = True
        return True
    except KeyboardInterrupt:
        return False
    finally:
        if not finished:
            runner.kill()
