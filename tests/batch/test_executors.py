"""The job pool's start-up and stop: a Ctrl-C that lands as the workers start leaves none behind."""

from __future__ import annotations

import contextlib
import multiprocessing.forkserver
import multiprocessing.resource_tracker

import psutil
import pytest

from fingerexo_cli.batch import executors
from fingerexo_cli.batch.executors import JobPool
from fingerexo_cli.errors import SpecError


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


def _listener(greeting: bytes | None):
    """A TCP server on a free port that sends ``greeting`` to whoever connects (None: says nothing)."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)

    def serve():
        with contextlib.suppress(OSError):
            while True:
                conn, _ = server.accept()
                if greeting:
                    conn.sendall(greeting)
                threading.Timer(3.0, conn.close).start()

    threading.Thread(target=serve, daemon=True).start()
    return server, f"tcp://127.0.0.1:{server.getsockname()[1]}"


@pytest.mark.parametrize("greeting, text", [(None, "no Dask scheduler answered"),
                                            (b"SSH-2.0-OpenSSH_9.6\r\n", "not a Dask scheduler")],
                         ids=["silent", "another-protocol"])
def test_a_scheduler_address_where_something_else_listens_is_one_line(greeting, text, monkeypatch):
    from fingerexo_cli.batch import executors

    monkeypatch.setattr(executors, "PROBE_TIMEOUT_S", 0.5)
    server, address = _listener(greeting)
    with server, pytest.raises(SpecError, match=text):
        executors.check_scheduler_address(address)


@pytest.mark.parametrize("address", ["not-an-address", "tcp://127.0.0.1:notaport"])
def test_a_scheduler_address_that_does_not_parse_is_one_line(address):
    from fingerexo_cli.batch.executors import check_scheduler_address

    with pytest.raises(SpecError, match="not a Dask scheduler address"):
        check_scheduler_address(address)


def test_a_real_scheduler_passes_the_check():
    from distributed import LocalCluster

    from fingerexo_cli.batch.executors import check_scheduler_address

    with LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        check_scheduler_address(cluster.scheduler_address)
