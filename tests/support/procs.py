"""Real ``sim-autopilot`` and ``rta daemon`` processes on 127.0.0.1, and what they leave behind.

:class:`LoopbackPair` writes the mission file (both processes read the same one),
starts the processes with their stderr in files, and stops every process it started
by its own pid (SIGTERM, then SIGKILL after a grace period) in :meth:`LoopbackPair.close`,
which a ``with`` block always calls. Helpers read a process's RSS and UDP ports from
``/proc``, the daemon's final counters from its stderr, and its ``.tlog``.
"""

import ast
import math
import os
import re
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission
from mavio import MavEndpoint
from rta.loopback import autopilot_command, daemon_command, free_udp_port, write_mission

__all__ = [
    "DaemonStats",
    "LoopbackPair",
    "Proc",
    "check_setpoints",
    "daemon_config",
    "daemon_stats",
    "read_tlog",
    "rss_kb",
    "udp_drops",
    "udp_ports",
    "with_sim",
    "write_mission_file",
]

STOP_GRACE_S = 5.0
_STOP_LINE = re.compile(r"RTA daemon stopped: (\{.*?\}); link (\{.*\})\s*$", re.MULTILINE)
#: The wire carries float32: a rate at its limit may read back a few ulp beyond it.
FLOAT32_TOLERANCE = 1e-6


def with_sim(mission: Mission, **sim) -> Mission:
    """The mission with some ``sim`` keys replaced."""
    return mission.model_copy(update={"sim": mission.sim.model_copy(update=sim)})


def write_mission_file(mission: Mission, path: Path, signing_key_file: str | None = None) -> Path:
    """Write ``mission`` as YAML; ``signing_key_file`` is written as given (may be relative)."""
    data = mission.model_dump(mode="json", by_alias=True)
    data["mavlink"]["signing_key_file"] = signing_key_file
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def daemon_config(mission: Mission, path: Path) -> tuple[Path, int]:
    """Write ``mission`` to ``path`` with the daemon's link on a free port; (file, port).

    The test plays the autopilot on ``udpin:127.0.0.1:PORT``.
    """
    port = free_udp_port()
    link = mission.mavlink.model_copy(update={"rta_url": f"udpout:127.0.0.1:{port}"})
    return write_mission(mission.model_copy(update={"mavlink": link}), path), port


def daemon_heard_by(
    autopilot: MavEndpoint, config: Path, log_dir: Path, start_s: float = 20.0
) -> subprocess.Popen:
    """Start ``rta daemon`` on ``config`` and wait until ``autopilot`` hears it (bounded).

    ``autopilot`` is the test's end of the link (``udpin`` on the port of
    :func:`daemon_config`); the caller stops the daemon by its pid.
    """
    daemon = subprocess.Popen(
        daemon_command(config, log_dir), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + start_s
    try:
        while not any(m.get_srcComponent() == 191 for m in autopilot.poll(0.2)):
            assert time.monotonic() < deadline, f"the daemon did not start in {start_s:.0f} s"
            assert daemon.poll() is None, f"the daemon exited with {daemon.returncode}"
    except BaseException:
        daemon.terminate()
        daemon.wait(timeout=10)
        raise
    return daemon


def rss_kb(pid: int) -> int:
    """Resident set size of a live process (kB), from ``/proc/PID/status``."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmRSS in /proc/{pid}/status")


def _udp_sockets(pid: int) -> list[list[str]]:
    """The ``/proc/net/udp`` rows of the sockets a process holds (Linux)."""
    inodes = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    rows = []
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        rows += [f for f in (line.split() for line in lines) if len(f) > 12 and f[9] in inodes]
    return rows


def udp_ports(pid: int) -> list[int]:
    """Local UDP ports of the sockets a process holds (Linux ``/proc``)."""
    return [int(row[1].rsplit(":", 1)[1], 16) for row in _udp_sockets(pid)]


def udp_drops(pid: int) -> int:
    """Datagrams the kernel dropped on a process's UDP sockets (receive buffer full)."""
    return sum(int(row[12]) for row in _udp_sockets(pid))


@dataclass(frozen=True)
class DaemonStats:
    """The daemon's final line: core counters (with the table gauges) and link counters."""

    core: dict
    link: dict


def daemon_stats(log_text: str) -> DaemonStats:
    """Parse ``RTA daemon stopped: {...}; link {...}`` (the last one in the log)."""
    found = _STOP_LINE.findall(log_text)
    if not found:
        raise AssertionError(
            f"no 'RTA daemon stopped' line in the daemon's log:\n{log_text[-2000:]}"
        )
    core, link = found[-1]
    return DaemonStats(ast.literal_eval(core), ast.literal_eval(link))


class Proc:
    """One child process, its stderr in a file, stopped only by its own pid."""

    def __init__(
        self, name: str, argv: list[str], log_path: Path, cwd: Path, env: dict | None = None
    ) -> None:
        self.name = name
        self.argv = argv
        self.log_path = log_path
        self._log = log_path.open("w")
        self.popen = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._log,
            cwd=cwd,
            env=env,
            start_new_session=True,
        )
        self.pid = self.popen.pid

    @property
    def alive(self) -> bool:
        """Still running."""
        return self.popen.poll() is None

    def log_text(self) -> str:
        """Everything written to stderr so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait_log(self, pattern: str, deadline_s: float) -> None:
        """Wait until ``pattern`` (regex) appears in the log; fail with the log's tail."""
        end = time.monotonic() + deadline_s
        while not re.search(pattern, self.log_text()):
            if not self.alive:
                raise AssertionError(
                    f"{self.name} exited with {self.popen.returncode} before logging "
                    f"{pattern!r}:\n{self.log_text()[-3000:]}"
                )
            if time.monotonic() > end:
                raise AssertionError(
                    f"{self.name} did not log {pattern!r} within {deadline_s:.0f} s:\n"
                    f"{self.log_text()[-3000:]}"
                )
            time.sleep(0.05)

    def wait(self, deadline_s: float) -> int:
        """Wait for the process to exit by itself; fail after ``deadline_s``."""
        try:
            return self.popen.wait(timeout=deadline_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"{self.name} (pid {self.pid}) still running after {deadline_s:.0f} s:\n"
                f"{self.log_text()[-3000:]}"
            ) from None

    def stop(self, sig: int = signal.SIGTERM) -> int:
        """Send ``sig`` (SIGTERM by default) to our pid; SIGKILL after a grace period."""
        if self.alive:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=STOP_GRACE_S)
        self._log.close()
        return self.popen.returncode

    def kill(self) -> int:
        """SIGKILL our pid (a crash: no clean shutdown)."""
        return self.stop(signal.SIGKILL)


class LoopbackPair:
    """The mock autopilot and the daemon as two processes, optionally through a relay.

    Parameters
    ----------
    mission : Mission
        The flight; its ``mavlink`` URLs are replaced by free loopback ports.
    work_dir : Path
        Mission file, result, logs.
    lockstep : bool
        Lockstep (``--lockstep``) or real time (``--no-lockstep``).
    speed : float, optional
        Real-time factor.
    daemon_target_port : int, optional
        The port the daemon's ``udpout`` link sends to (a relay's front port);
        default the autopilot's port.
    signing_key_file : str, optional
        Written into the mission file as given (relative to ``work_dir``).
    wait_rta_s : float
        The autopilot's ``--wait-rta``.
    autopilot_port : int, optional
        The autopilot's ``udpin`` port; a free one by default.
    env : dict, optional
        Environment of both processes (default: ours).
    """

    def __init__(
        self,
        mission: Mission,
        work_dir: Path,
        lockstep: bool = True,
        speed: float | None = None,
        daemon_target_port: int | None = None,
        signing_key_file: str | None = None,
        wait_rta_s: float = 30.0,
        autopilot_port: int | None = None,
        env: dict | None = None,
    ) -> None:
        self.work_dir = work_dir
        self.env = env
        self.port = autopilot_port or free_udp_port()
        link = mission.mavlink.model_copy(
            update={
                "autopilot_url": f"udpin:127.0.0.1:{self.port}",
                "rta_url": f"udpout:127.0.0.1:{daemon_target_port or self.port}",
            }
        )
        self.mission = mission.model_copy(update={"mavlink": link})
        self.config = write_mission_file(
            self.mission, work_dir / "mission.yaml", signing_key_file=signing_key_file
        )
        self.lockstep = lockstep
        self.speed = speed
        self.wait_rta_s = wait_rta_s
        self.log_dir = work_dir / "logs"
        self.log_dir.mkdir(exist_ok=True)
        # an empty working folder: relative paths must resolve from the mission's folder
        self.cwd = work_dir / "cwd"
        self.cwd.mkdir(exist_ok=True)
        self.result_path = work_dir / "result.json"
        self.daemons: list[Proc] = []
        self.autopilots: list[Proc] = []

    def __enter__(self) -> "LoopbackPair":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def daemon(self) -> Proc:
        """The latest daemon started."""
        return self.daemons[-1]

    @property
    def autopilot(self) -> Proc:
        """The latest autopilot started."""
        return self.autopilots[-1]

    def start(self, daemon_ready_s: float = 30.0) -> None:
        """Start the daemon and the autopilot together; return once the daemon serves.

        The autopilot waits for the daemon's heartbeat (``--wait-rta``) before it flies,
        so both can start at once and import in parallel.
        """
        daemon = self._spawn_daemon()
        self.start_autopilot()
        daemon.wait_log(r"RTA daemon \(", daemon_ready_s)

    def start_daemon(self, ready_s: float = 30.0, options: tuple[str, ...] = ()) -> Proc:
        """Start one more daemon (its own log file, ``options`` added to its command line)
        and wait until its loop runs."""
        proc = self._spawn_daemon(options)
        proc.wait_log(r"RTA daemon \(", ready_s)
        return proc

    def _spawn_daemon(self, options: tuple[str, ...] = ()) -> Proc:
        n = len(self.daemons) + 1
        argv = [*daemon_command(self.config, self.log_dir / f"daemon-{n}"), *options]
        proc = Proc(f"rta daemon #{n}", argv, self.log_dir / f"daemon-{n}.log", self.cwd, self.env)
        self.daemons.append(proc)
        return proc

    def start_autopilot(self, result_path: Path | None = None) -> Proc:
        """Start one more autopilot (its own log file; the result goes to ``result_path``)."""
        n = len(self.autopilots) + 1
        argv = autopilot_command(
            self.config, result_path or self.result_path, self.lockstep, self.speed
        )
        argv += ["--wait-rta", str(self.wait_rta_s)]
        proc = Proc(
            f"sim-autopilot #{n}", argv, self.log_dir / f"autopilot-{n}.log", self.cwd, self.env
        )
        self.autopilots.append(proc)
        return proc

    def daemon_port(self, deadline_s: float = 10.0) -> int:
        """The UDP port of the latest daemon's link socket."""
        end = time.monotonic() + deadline_s
        while True:
            ports = udp_ports(self.daemon.pid)
            if ports:
                return ports[0]
            if time.monotonic() > end:
                raise AssertionError(f"no UDP socket found for {self.daemon.name}")
            time.sleep(0.05)

    def wait_flight(self, deadline_s: float, result_path: Path | None = None) -> dict:
        """Wait for the latest autopilot to end its flight; returns its result."""
        code = self.autopilot.wait(deadline_s)
        path = result_path or self.result_path
        assert code == 0 and path.exists(), (
            f"sim-autopilot exited with {code}:\n{self.autopilot.log_text()[-3000:]}"
        )
        return read_json(path)

    def stop_daemon(self) -> DaemonStats:
        """SIGTERM the latest daemon; its final counters."""
        code = self.daemon.stop()
        assert code in (0, -signal.SIGTERM), (
            f"{self.daemon.name} exited with {code}:\n{self.daemon.log_text()[-3000:]}"
        )
        return daemon_stats(self.daemon.log_text())

    def tlog(self, index: int = -1) -> Path:
        """The ``.tlog`` of a daemon (the latest by default)."""
        n = (len(self.daemons) + index + 1) if index < 0 else index + 1
        logs = sorted((self.log_dir / f"daemon-{n}").glob("rta-*.tlog"))
        assert logs, f"daemon #{n} wrote no .tlog"
        return logs[-1]

    def close(self) -> None:
        """Stop every process still running, each by its own pid."""
        for proc in self.autopilots + self.daemons:
            proc.stop()


def read_json(path: Path) -> dict:
    """A JSON file."""
    import json

    return json.loads(path.read_text())


def read_tlog(path: Path, types: set[str] | None = None) -> list:
    """Messages of a ``.tlog``, read with pymavlink's ``mavutil`` (MAVLink 2)."""
    from pymavlink import mavutil

    previous = os.environ.get("MAVLINK20")
    os.environ["MAVLINK20"] = "1"
    try:
        log = mavutil.mavlink_connection(str(path))
        try:
            out = []
            while (msg := log.recv_match(type=list(types) if types else None)) is not None:
                out.append(msg)
            return out
        finally:
            log.close()
    finally:
        if previous is None:
            del os.environ["MAVLINK20"]
        else:
            os.environ["MAVLINK20"] = previous


def check_setpoints(messages: list, mission: Mission, rta_component_id: int = 191) -> list[str]:
    """Problems with the daemon's SET_ATTITUDE_TARGETs: non-finite, outside the limits.

    Only messages from the daemon's own ids are judged (a ``.tlog`` also holds what
    was received). Rates must be finite and within ``vehicle.limits`` (up to float32
    rounding), the yaw rate finite, the thrust in [0, 1], the target the autopilot.
    """
    limits = mission.vehicle.limits
    p_lo, p_hi = (math.radians(v) for v in limits.roll_rate_dps)
    q_lo, q_hi = (math.radians(v) for v in limits.pitch_rate_dps)
    tol = FLOAT32_TOLERANCE
    problems = []
    for msg in messages:
        if msg.get_type() != "SET_ATTITUDE_TARGET":
            continue
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (
            mission.mavlink.system_id,
            rta_component_id,
        ):
            continue
        values = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust)
        where = f"SET_ATTITUDE_TARGET t={msg.time_boot_ms} ms {values}"
        if not all(math.isfinite(v) for v in values):
            problems.append(f"{where}: not finite")
            continue
        if not p_lo * (1 + tol) <= msg.body_roll_rate <= p_hi * (1 + tol):
            problems.append(f"{where}: roll rate outside [{p_lo}, {p_hi}] rad/s")
        if not q_lo * (1 + tol) <= msg.body_pitch_rate <= q_hi * (1 + tol):
            problems.append(f"{where}: pitch rate outside [{q_lo}, {q_hi}] rad/s")
        if not 0.0 <= msg.thrust <= 1.0:
            problems.append(f"{where}: thrust outside [0, 1]")
        if msg.type_mask != mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            problems.append(f"{where}: type_mask {msg.type_mask}")
        if (msg.target_system, msg.target_component) != (
            mission.mavlink.system_id,
            mission.mavlink.autopilot_component_id,
        ):
            problems.append(f"{where}: target {msg.target_system}/{msg.target_component}")
    return problems
