"""``rta loopback``: the mock autopilot and the daemon as two processes on 127.0.0.1.

Both processes get a copy of the mission file with the link on a free loopback UDP
port (the autopilot listens, the daemon connects) and, with ``--filter``, the
filter name replaced. In lockstep, on a machine with two CPUs or more, both poll
without blocking for :data:`~mavio.busypoll.LOCKSTEP_WINDOW_S` after each message
(:mod:`mavio.busypoll`; the daemon with ``--busy-poll``, the autopilot by its lockstep
default). The command waits for the autopilot to finish the flight
(bounded by a time-out), stops the daemon by its process id, and returns the
autopilot's ground-truth result. Stopped early by SIGINT or SIGTERM
(:class:`~rta.stop_signals.StopSignals`), it stops the autopilot first, which ends its
flight and writes its result as far as it flew (``completed`` false).
"""

import json
import logging
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from fixedwing.errors import FixedWingError
from fixedwing.mission import Mission
from mavio.busypoll import lockstep_window_s
from mavio.wakeup import Wakeup
from rta.stop_signals import StopSignals
from sim_autopilot.cli import DEFAULT_LOCKSTEP_WAIT_S
from sim_autopilot.metrics import write_result

__all__ = [
    "LoopbackError",
    "LoopbackRun",
    "autopilot_command",
    "daemon_command",
    "free_udp_port",
    "loopback_command",
    "run_loopback",
    "write_mission",
]

log = logging.getLogger("rta.loopback")

_STOP_GRACE_S = 5.0
#: Period of the wait for a child's exit where the OS has no process descriptors (s).
_EXIT_POLL_S = 0.01


class LoopbackError(FixedWingError, RuntimeError):
    """A loopback process failed or the flight did not end in time."""


@dataclass(frozen=True)
class LoopbackRun:
    """A finished loopback flight."""

    result: dict
    trace_path: Path | None
    log_dir: Path


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def write_mission(mission: Mission, path: Path) -> Path:
    """Write ``mission`` as a mission file that loads back to the same mission."""
    data = mission.model_dump(mode="json", by_alias=True)
    key = mission.mavlink.signing_key_file
    if key is not None and not Path(key).is_absolute() and mission.source is not None:
        data["mavlink"]["signing_key_file"] = str((mission.source.parent / key).resolve())
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def daemon_command(
    config: Path, log_dir: Path, busy_poll_s: float = 0.0, verbose: bool = False
) -> list[str]:
    """The command line of ``rta daemon`` on mission file ``config``, logging into ``log_dir``.

    ``busy_poll_s`` > 0 adds ``--busy-poll`` (:mod:`mavio.busypoll`); ``verbose``, ``-v``.
    """
    argv = [sys.executable, "-m", "rta", *(["-v"] if verbose else []), "daemon"]
    argv += ["--config", str(config), "--log-dir", str(log_dir)]
    if busy_poll_s > 0.0:
        argv += ["--busy-poll", f"{busy_poll_s:g}"]
    return argv


def autopilot_command(
    config: Path,
    result: Path,
    lockstep: bool,
    speed: float | None = None,
    trace: Path | None = None,
    verbose: bool = False,
) -> list[str]:
    """The command line of the mock autopilot on ``config``, writing its result to ``result``."""
    argv = [sys.executable, "-m", "sim_autopilot", "--config", str(config), "--result", str(result)]
    argv.append("--lockstep" if lockstep else "--no-lockstep")
    # in real time too, take off only once the daemon answers: the flight is the RTA's
    argv += ["--wait-rta", f"{DEFAULT_LOCKSTEP_WAIT_S:g}"]
    if speed is not None:
        argv += ["--speed", str(speed)]
    if trace is not None:
        argv += ["--trace", str(trace)]
    if verbose:
        argv.append("-v")
    return argv


def run_loopback(
    mission: Mission,
    work_dir: Path,
    lockstep: bool = True,
    speed: float | None = None,
    log_dir: Path | None = None,
    trace: bool = False,
    timeout_s: float | None = None,
    stop: StopSignals | None = None,
    verbose: bool = False,
) -> LoopbackRun:
    """Fly ``mission`` with both processes on loopback UDP; see the module docstring.

    With ``stop``, a SIGINT or SIGTERM ends the flight early: the autopilot is stopped by
    its process id and its result, ``completed`` false, is returned as any other.
    ``verbose`` starts both with ``-v`` (DEBUG lines in their logs in ``log_dir``).
    """
    port = free_udp_port()
    link = mission.mavlink.model_copy(
        update={"autopilot_url": f"udpin:127.0.0.1:{port}", "rta_url": f"udpout:127.0.0.1:{port}"}
    )
    config = write_mission(mission.model_copy(update={"mavlink": link}), work_dir / "mission.yaml")
    result_path = work_dir / "result.json"
    trace_path = work_dir / "trace.npz" if trace else None
    log_dir = log_dir or work_dir / "logs"
    autopilot_cmd = autopilot_command(config, result_path, lockstep, speed, trace_path, verbose)
    # in lockstep both processes poll without blocking while the other works on the step
    # (the autopilot by its own default): each would otherwise wake on a cold CPU
    daemon_cmd = daemon_command(
        config, log_dir, lockstep_window_s() if lockstep else 0.0, verbose=verbose
    )
    if timeout_s is None:
        pace = 1.0 if lockstep else 1.0 / (speed or 1.0)
        timeout_s = 60.0 + 2.0 * mission.sim.duration_s * pace
    log_dir.mkdir(parents=True, exist_ok=True)
    with (
        (log_dir / "daemon.log").open("w") as daemon_log,
        (log_dir / "autopilot.log").open("w") as autopilot_log,
    ):
        daemon = subprocess.Popen(daemon_cmd, stdout=subprocess.DEVNULL, stderr=daemon_log)
        autopilot = None
        try:
            autopilot = subprocess.Popen(
                autopilot_cmd, stdout=subprocess.DEVNULL, stderr=autopilot_log
            )
            ended = _wait_exit(autopilot, timeout_s, None if stop is None else stop.wakeup)
            stopped = stop is not None and stop.requested()
            if not ended and not stopped:
                raise LoopbackError(
                    f"the flight did not end within {timeout_s:.0f} s"
                    + _tail(log_dir / "autopilot.log")
                )
            # at once if the flight ended; stopped early, it ends it and writes what it flew
            code = _stop(autopilot)
            if stopped and not result_path.exists():
                raise LoopbackError(f"stopped by {stop.name} before the flight began: no result")
            if (code != 0 and not stopped) or not result_path.exists():
                raise LoopbackError(
                    f"sim-autopilot exited with code {code}" + _tail(log_dir / "autopilot.log")
                )
        finally:  # also when this process is interrupted: no child outlives it
            if autopilot is not None:
                _stop(autopilot)
            daemon_code = _stop(daemon)
    if daemon_code not in (0, -signal.SIGTERM):
        raise LoopbackError(
            f"rta daemon exited with code {daemon_code}" + _tail(log_dir / "daemon.log")
        )
    return LoopbackRun(json.loads(result_path.read_text()), trace_path, log_dir)


def _tail(path: Path, lines: int = 12) -> str:
    """The end of a child's log, for an error message (the log folder may be temporary)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:]
    except OSError:
        return ""
    return f"; last lines of {path.name}:\n  " + "\n  ".join(text) if text else ""


def _stop(process: subprocess.Popen) -> int:
    """Stop one child by its process id: SIGTERM, then SIGKILL after a grace period."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        if not _wait_exit(process, _STOP_GRACE_S):
            log.warning("process %d did not stop on SIGTERM: killing it", process.pid)
            process.kill()
    return process.wait()


def _wait_exit(process: subprocess.Popen, timeout_s: float, wakeup: Wakeup | None = None) -> bool:
    """Wait up to ``timeout_s`` for ``process`` to exit, or for ``wakeup``; True if it exited.

    Linux's process descriptor turns readable the moment the child exits, where
    ``Popen.wait`` with a time-out polls with sleeps of up to 50 ms: it noticed a child's
    exit 28 ms late (median of 8, against 3 ms here). Elsewhere it polls every 10 ms.
    """
    if process.poll() is not None:
        return True
    waits = [] if wakeup is None else [wakeup.fileno()]
    try:
        pidfd = os.pidfd_open(process.pid)
    except (AttributeError, OSError):  # no pidfd_open (not Linux 5.3 or later)
        deadline = time.monotonic() + timeout_s
        while process.poll() is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or (waits and select.select(waits, [], [], 0.0)[0]):
                return False
            time.sleep(min(remaining, _EXIT_POLL_S))
        return True
    try:
        select.select([pidfd, *waits], [], [], timeout_s)
    finally:
        os.close(pidfd)
    return process.poll() is not None


def loopback_command(mission: Mission, result: Path | None, plot: Path | None, **options) -> dict:
    """What ``rta loopback`` does: run, write the result, plot; returns the result.

    ``options`` go to :func:`run_loopback` (``stop`` among them: a flight stopped early
    is written and plotted as far as it went).
    """
    with tempfile.TemporaryDirectory(prefix="rta-loopback-") as tmp:
        started = time.monotonic()
        run = run_loopback(mission, Path(tmp), trace=plot is not None, **options)
        log.info("loopback flight took %.1f s", time.monotonic() - started)
        if result is not None:
            write_result(run.result, result)
        if plot is not None:
            import numpy as np

            from rta.plot import plot_flight

            with np.load(run.trace_path) as data:
                trace = {k: data[k] for k in data.files}
            plot_flight(mission, trace, run.result, plot)
        return run.result
