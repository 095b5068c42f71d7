"""A stop request ends the daemon's wait for input at once (mavio.wakeup).

Without the wakeup a waiting daemon saw the request only when its poll time-out ran
out: the test makes that time-out a minute long, so the daemon stops within the join's
bound only if the request itself ends the wait.
"""

import select
import threading

import rta.daemon.service as service
from fixedwing.mission import load_mission
from mavio.wakeup import Wakeup
from rta.daemon import DaemonOptions, RTADaemon
from rta.loopback import free_udp_port

CONFIG = "configs/uav-static-25.yaml"
JOIN_S = 10.0  # far below the minute-long wait, far above any stall of a loaded machine


def test_a_wake_makes_its_descriptor_readable_until_closed():
    wakeup = Wakeup()
    try:
        assert select.select([wakeup], [], [], 0.0)[0] == []
        wakeup.wake()
        assert select.select([wakeup], [], [], JOIN_S)[0] == [wakeup]
    finally:
        wakeup.close()
    wakeup.wake()  # after close: nothing, and no exception


def test_a_stop_request_ends_a_minute_long_wait_for_input(monkeypatch):
    monkeypatch.setattr(service, "_POLL_S", 60.0)
    # a link nothing talks to: the daemon waits in select for the whole time-out
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    daemon = RTADaemon(load_mission(CONFIG), DaemonOptions(autopilot_url=url))
    waiting = threading.Event()
    poll = daemon._poll

    def poll_and_tell(timeout_s: float) -> bool:
        waiting.set()
        return poll(timeout_s)

    monkeypatch.setattr(daemon, "_poll", poll_and_tell)
    serving = threading.Thread(target=daemon.run, daemon=True)
    serving.start()
    assert waiting.wait(JOIN_S), "the daemon never reached its wait for input"
    daemon.request_stop()
    serving.join(JOIN_S)
    assert not serving.is_alive(), "the stop request did not end the wait"
