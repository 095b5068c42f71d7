"""A loopback UDP relay between the daemon and the autopilot, with faults on demand.

The daemon's ``udpout`` URL points at :attr:`UdpRelay.front_port`; the relay forwards
each datagram from its back socket to the autopilot's ``udpin`` port, and the
autopilot's datagrams back to the daemon's address (learnt from its latest
datagram, so a restarted daemon on a new port is followed). Each direction has its
own :class:`Faults`, read at every datagram, so a test may change them while the
flight goes on:

- ``loss``: drop with this probability (seeded);
- ``delay_s``: deliver this much later (constant, so order is kept);
- ``reorder`` and ``reorder_hold_s``: hold a datagram back by an extra time with this
  probability, so datagrams sent after it overtake it;
- ``cut``: drop everything; ``drop_msgids``: drop only these message ids;
- ``keep_one_in``: ``{msgid: n}``, pass on only every ``n``-th datagram of that id
  (a message the sender streams at a lower rate than the rest).

:meth:`UdpRelay.schedule` changes faults at a vehicle time: the relay thread applies
the change before it forwards the first datagram that shows that time, so a window
starts and ends exactly where the test says however fast the lockstep flight runs
(a test thread polling the vehicle time would lag by its poll interval).

Bounded: at most :data:`MAX_PENDING` datagrams wait for their time (further ones are
dropped and counted as ``overflow``); the lists the tap keeps have a maximum length.

The tap reads what passes (before faults are applied): the vehicle time of the
autopilot's ATTITUDE (:attr:`UdpRelay.vehicle_time_s`), and of each SET_ATTITUDE_TARGET
and STATUSTEXT from the daemon the vehicle time at which it passed and what it said.
"""

import collections
import heapq
import itertools
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["MAX_PENDING", "Faults", "UdpRelay", "TO_AUTOPILOT", "TO_DAEMON"]

TO_AUTOPILOT = "to_autopilot"
TO_DAEMON = "to_daemon"
MAX_PENDING = 20_000
_TAP_LENGTH = 200_000
_READ_BATCH = 256
_IDLE_WAIT_S = 0.01

_ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
_SET_ATTITUDE_TARGET = mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
_STATUSTEXT = mavlink2.MAVLINK_MSG_ID_STATUSTEXT


@dataclass
class Faults:
    """What happens to the datagrams of one direction (changed freely while running)."""

    loss: float = 0.0
    delay_s: float = 0.0
    reorder: float = 0.0
    reorder_hold_s: float = 0.005
    cut: bool = False
    drop_msgids: frozenset[int] = field(default_factory=frozenset)
    keep_one_in: dict[int, int] = field(default_factory=dict)


def _msgid(data: bytes) -> int | None:
    if len(data) >= 10 and data[0] == mavlink2.PROTOCOL_MARKER_V2:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == mavlink2.PROTOCOL_MARKER_V1:
        return data[5]
    return None


class UdpRelay:
    """Forward datagrams between the daemon (front) and the autopilot (back) with faults.

    Parameters
    ----------
    autopilot_port : int
        The autopilot's ``udpin`` port on 127.0.0.1.
    seed : int
        Seed of the loss and reordering draws.
    """

    def __init__(self, autopilot_port: int, seed: int = 0) -> None:
        self.autopilot = ("127.0.0.1", autopilot_port)
        self.faults = {TO_AUTOPILOT: Faults(), TO_DAEMON: Faults()}
        self.counters = {TO_AUTOPILOT: collections.Counter(), TO_DAEMON: collections.Counter()}
        self.daemon_address: tuple[str, int] | None = None
        self.vehicle_time_s = -1.0
        self.setpoints: collections.deque = collections.deque(maxlen=_TAP_LENGTH)
        self.statustexts: collections.deque = collections.deque(maxlen=1000)
        self._rng = random.Random(seed)
        self._decoder = mavlink2.MAVLink(None)
        self._decoder.robust_parsing = True
        self._pending: list = []
        self._order = itertools.count()
        self._scheduled: list = []
        self._schedule_lock = threading.Lock()
        self._front = self._socket()
        self._back = self._socket()
        self.front_port = self._front.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp-relay", daemon=True)
        self._error: BaseException | None = None

    @staticmethod
    def _socket() -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        return sock

    def __enter__(self) -> "UdpRelay":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Start forwarding in a thread."""
        self._thread.start()

    def close(self) -> None:
        """Stop the thread (bounded wait) and close both sockets; idempotent."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._front.close()
        self._back.close()
        if self._error is not None:
            raise RuntimeError("the UDP relay thread failed") from self._error

    def wait_vehicle_time(self, t_s: float, deadline_s: float, why: str) -> None:
        """Wait until the autopilot's ATTITUDE has reached ``t_s`` (bounded, with a message)."""
        end = time.monotonic() + deadline_s
        while self.vehicle_time_s < t_s:
            if time.monotonic() > end:
                raise AssertionError(
                    f"{why}: vehicle time still {self.vehicle_time_s:.2f} s after "
                    f"{deadline_s:.0f} s, waiting for {t_s:.2f} s"
                )
            if self._error is not None:
                raise RuntimeError("the UDP relay thread failed") from self._error
            time.sleep(0.005)

    def schedule(self, t_s: float, direction: str, **changes: object) -> None:
        """Set ``changes`` on the :class:`Faults` of ``direction`` at vehicle time ``t_s``."""
        for key in changes:
            if not hasattr(self.faults[direction], key):
                raise TypeError(f"Faults has no field {key!r}")
        with self._schedule_lock:
            heapq.heappush(self._scheduled, (t_s, next(self._order), direction, changes))

    def _apply_scheduled(self) -> None:
        with self._schedule_lock:
            while self._scheduled and self._scheduled[0][0] <= self.vehicle_time_s:
                _, _, direction, changes = heapq.heappop(self._scheduled)
                for key, value in changes.items():
                    setattr(self.faults[direction], key, value)

    def setpoints_between(self, t0_s: float, t1_s: float) -> list[tuple[float, int]]:
        """``(vehicle time when it passed, echoed time_boot_ms)`` of setpoints in [t0, t1]."""
        return [s for s in list(self.setpoints) if t0_s <= s[0] <= t1_s]

    # -- the thread ---------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                wait = _IDLE_WAIT_S
                if self._pending:
                    wait = min(wait, max(0.0, self._pending[0][0] - now))
                readable, _, _ = select.select([self._front, self._back], [], [], wait)
                for sock in readable:
                    self._read(sock)
                self._deliver(time.monotonic())
        except BaseException as exc:  # reported by close() and wait_vehicle_time()
            self._error = exc

    def _read(self, sock: socket.socket) -> None:
        for _ in range(_READ_BATCH):
            try:
                data, address = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue
            if sock is self._front:
                self.daemon_address = address[:2]
                self._offer(TO_AUTOPILOT, data)
            else:
                self._offer(TO_DAEMON, data)

    def _offer(self, direction: str, data: bytes) -> None:
        counters = self.counters[direction]
        counters["received"] += 1
        msgid = _msgid(data)
        self._tap(direction, msgid, data)
        self._apply_scheduled()
        faults = self.faults[direction]
        if faults.cut or (msgid is not None and msgid in faults.drop_msgids):
            counters["dropped_cut"] += 1
            return
        if msgid in faults.keep_one_in:
            counters[f"seen_{msgid}"] += 1
            if (counters[f"seen_{msgid}"] - 1) % faults.keep_one_in[msgid]:
                counters["dropped_decimated"] += 1
                return
        if faults.loss > 0.0 and self._rng.random() < faults.loss:
            counters["dropped_loss"] += 1
            return
        due = time.monotonic() + faults.delay_s
        if faults.reorder > 0.0 and self._rng.random() < faults.reorder:
            due += faults.reorder_hold_s
            counters["held_back"] += 1
        if len(self._pending) >= MAX_PENDING:
            counters["overflow"] += 1
            return
        heapq.heappush(self._pending, (due, next(self._order), direction, data))

    def _deliver(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._pending)
            if direction == TO_AUTOPILOT:
                sock, destination = self._back, self.autopilot
            else:
                sock, destination = self._front, self.daemon_address
            if destination is None:
                self.counters[direction]["no_peer"] += 1
                continue
            try:
                sock.sendto(data, destination)
                self.counters[direction]["forwarded"] += 1
            except OSError:
                self.counters[direction]["send_error"] += 1

    def _tap(self, direction: str, msgid: int | None, data: bytes) -> None:
        wanted = (_ATTITUDE,) if direction == TO_DAEMON else (_SET_ATTITUDE_TARGET, _STATUSTEXT)
        if msgid not in wanted:
            return
        try:
            msg = self._decoder.decode(bytearray(data))
        except Exception:  # a relay only watches; a frame it cannot read is not its business
            return
        if msgid == _ATTITUDE:
            t_s = msg.time_boot_ms / 1000.0
            # a clock more than 2 s back is a restarted autopilot; less is reordering
            self.vehicle_time_s = (
                t_s if t_s < self.vehicle_time_s - 2.0 else max(self.vehicle_time_s, t_s)
            )
        elif msgid == _SET_ATTITUDE_TARGET:
            self.setpoints.append((self.vehicle_time_s, msg.time_boot_ms))
        else:
            text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
            self.statustexts.append((self.vehicle_time_s, text.rstrip("\x00")))
