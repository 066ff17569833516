"""The job pool's start-up and stop: a Ctrl-C that lands as the workers start leaves none behind."""

from __future__ import annotations

import contextlib
import multiprocessing.forkserver
import multiprocessing.resource_tracker

import psutil
import pytest

from fingerexo_cli.batch import executors
from fingerexo_cli.batch.executors import JobPool


def _workers() -> list[psutil.Process]:
    """This process's descendants that run jobs (the forkserver and the resource tracker, which outlive
    pools, excluded)."""
    helpers = {getattr(multiprocessing.forkserver._forkserver, "_forkserver_pid", None),
               getattr(multiprocessing.resource_tracker._resource_tracker, "_pid", None)}
    return [p for p in psutil.Process().children(recursive=True)
            if p.pid not in helpers and p.is_running() and p.status() != psutil.STATUS_ZOMBIE]


def test_ctrl_c_as_the_workers_start_kills_them(monkeypatch):
    @contextlib.contextmanager
    def ctrl_c_at_the_end():
        yield
        raise KeyboardInterrupt      # where the deferred Ctrl-C lands: after the workers started

    monkeypatch.setattr(executors, "ctrl_c_deferred", ctrl_c_at_the_end)
    before = {p.pid for p in _workers()}
    with pytest.raises(KeyboardInterrupt):
        JobPool(2, max_jobs=2)
    # gone when the exception arrives, not later as the abandoned pool winds itself down: a command that
    # exits on this Ctrl-C at once would otherwise leave a worker starting up past the interpreter's exit
    assert not [p.pid for p in _workers() if p.pid not in before]


def test_jobs_come_back_in_order_and_the_workers_end():
    before = {p.pid for p in _workers()}
    with JobPool(2, max_jobs=6) as pool:
        assert pool.workers == 2
        assert pool.map(abs, [-3, 2, -1, 0, -5, 4]) == [3, 2, 1, 0, 5, 4]
    assert not [p.pid for p in _workers() if p.pid not in before]
