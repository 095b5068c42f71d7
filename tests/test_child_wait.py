"""Waiting for a child to exit, or for a stop signal (rta.loopback, rta.stop_signals).

``rta loopback`` waits for its autopilot on the child's Linux process descriptor, which
a stop signal's wakeup interrupts; without ``os.pidfd_open`` it polls. Both ways must
see the exit and the wakeup, and leave a child that is still running alone.
"""

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest

from rta.loopback import _wait_exit
from rta.stop_signals import StopSignals

BOUND_S = 30.0  # far above any stall of a loaded machine: the waits end long before


@contextlib.contextmanager
def child(seconds: float) -> Iterator[subprocess.Popen]:
    """A Python child that sleeps ``seconds`` and exits 0; killed by its pid at the end."""
    process = subprocess.Popen([sys.executable, "-S", "-c", f"import time; time.sleep({seconds})"])
    try:
        yield process
    finally:
        process.kill()
        process.wait()


@pytest.fixture(params=["pidfd", "polling"])
def way(request, monkeypatch):
    if request.param == "polling":
        monkeypatch.delattr(os, "pidfd_open")
    return request.param


def test_the_wait_ends_when_the_child_exits(way):
    with child(0.2) as process:
        assert _wait_exit(process, BOUND_S) is True
        assert process.returncode == 0


def test_the_wait_ends_at_its_time_out_and_leaves_the_child_running(way):
    with child(BOUND_S) as process:
        assert _wait_exit(process, 0.1) is False
        assert process.poll() is None


def test_a_stop_signal_ends_the_wait_and_is_recorded(way):
    with child(BOUND_S) as process, StopSignals() as stop:
        assert not stop.requested()
        os.kill(os.getpid(), signal.SIGTERM)  # to this test process, by its own pid
        assert _wait_exit(process, BOUND_S, stop.wakeup) is False
        assert stop.requested() and stop.name == "SIGTERM" and stop.exit_code == 143
        assert process.poll() is None, "the child is left for the caller to stop"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL, "the handler is given back"
