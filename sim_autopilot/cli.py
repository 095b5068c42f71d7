"""The ``sim-autopilot`` command line (DESIGN.md section 9).

Exit codes: 0 the flight ended and its result was written, 1 the run failed (for
example the link could not be opened), 2 bad usage or configuration, 128 + the signal's
number (130, 143) when SIGINT or SIGTERM ended the flight early: its result is still
written, with ``completed`` false.
"""

import argparse
import gc
import json
import logging
import math
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from fixedwing.errors import ConfigError, FixedWingError
from fixedwing.mission import Mission, load_mission
from mavio import SigningError, UrlError, load_signing_key
from mavio.busypoll import LOCKSTEP_WINDOW_S, check_busy_poll, lockstep_window_s
from mavio.url import parse_url
from sim_autopilot.autopilot import AutopilotOptions, MockAutopilot
from sim_autopilot.metrics import check_distinct_paths, check_output_path

__all__ = ["check_mission_urls", "check_url", "main", "signing_key_for", "stopped_early_code"]

log = logging.getLogger("sim_autopilot")

DEFAULT_LOCKSTEP_WAIT_S = 30.0


def signing_key_for(mission: Mission) -> bytes | None:
    """The mission's signing key; a relative path is taken from the mission file's folder.

    A key that cannot be used raises :class:`SigningError` naming the mission file and
    its key ``mavlink.signing_key_file`` as well as the key file.
    """
    name = mission.mavlink.signing_key_file
    if name is None:
        return None
    path = Path(name)
    if not path.is_absolute() and mission.source is not None:
        path = mission.source.parent / path
    try:
        return load_signing_key(path)
    except SigningError as exc:
        source = f"{mission.source}: " if mission.source is not None else ""
        raise SigningError(f"{source}mavlink.signing_key_file: {exc}") from exc


def check_url(url: str, source: str) -> None:
    """Raise :class:`ConfigError` naming ``source`` (option or key) if ``url`` is not a link URL.

    A bad URL is bad usage or configuration (exit 2), found before anything starts.
    """
    try:
        parse_url(url)
    except UrlError as exc:
        raise ConfigError(f"{source}: {exc}") from exc


def check_mission_urls(mission: Mission, config: str) -> None:
    """Both link URLs of a mission file (exit 2 if either is bad), whichever one a command uses.

    The file is shared by the autopilot and the RTA, and by ``rta sim`` and ``rta loopback``,
    which open neither link: one that a command takes must work with the others too.
    """
    for key in ("autopilot_url", "rta_url"):
        check_url(getattr(mission.mavlink, key), f"{config}: mavlink.{key}")


def stopped_early_code(signum: int | None, result: dict, logger: logging.Logger) -> int | None:
    """128 + ``signum`` if that signal ended the flight before its end, said on ``logger``.

    None when no signal came, or one came after the flight had ended (``completed``): the
    run then exits as it would have. Shared with ``rta sim`` and ``rta loopback``.
    """
    if signum is None or result.get("completed", True):
        return None
    logger.warning(
        "stopped by %s after %.1f s of flight: the result is partial (completed: false)",
        signal.Signals(signum).name,
        result["duration_s"],
    )
    return 128 + signum


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sim-autopilot",
        description="Mock fixed-wing autopilot: Dubins physics behind a MAVLink 2 link.",
    )
    parser.add_argument("--config", required=True, help="mission YAML file")
    parser.add_argument("--listen", help="link URL (default: mavlink.autopilot_url)")
    parser.add_argument(
        "--lockstep",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="advance only on the RTA's answers (default: sim.lockstep, real time with --speed)",
    )
    parser.add_argument(
        "--speed", type=float, help="real-time factor (implies real time; not with --lockstep)"
    )
    parser.add_argument("--result", help="write the result JSON here at the end")
    parser.add_argument("--trace", help="write the flight's trace (.npz) here at the end")
    parser.add_argument(
        "--wait-rta",
        type=float,
        help=f"seconds to wait for the RTA before take-off "
        f"(default {DEFAULT_LOCKSTEP_WAIT_S:g} in lockstep, 0 in real time)",
    )
    parser.add_argument(
        "--busy-poll",
        type=float,
        metavar="SECONDS",
        help="after sending a step, read without blocking for this long before waiting "
        f"(default {LOCKSTEP_WINDOW_S:g} in lockstep with two CPUs or more, else 0)",
    )
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="debug logging: every setpoint refused"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the mock autopilot; returns the process exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        if args.speed is not None and not 0.0 < args.speed < math.inf:
            parser.error(f"--speed needs a positive, finite factor, not {args.speed:g}")
        if args.wait_rta is not None and not 0.0 <= args.wait_rta < math.inf:
            parser.error(f"--wait-rta needs a number of seconds >= 0, not {args.wait_rta:g}")
        if args.busy_poll is not None:
            try:
                check_busy_poll(args.busy_poll, "--busy-poll")
            except ValueError as exc:
                parser.error(str(exc))
        if args.speed is not None and args.lockstep:
            parser.error("--speed is a real-time factor: it cannot be combined with --lockstep")
        mission = load_mission(args.config)
        if args.lockstep is not None:
            lockstep = args.lockstep
        else:  # a speed factor asks for real time, whatever the file says
            lockstep = mission.sim.lockstep and args.speed is None
        for option, path in (("--result", args.result), ("--trace", args.trace)):
            if path is not None:
                check_output_path(path, option)
        check_distinct_paths(
            {"--config": args.config, "--result": args.result, "--trace": args.trace}
        )
        check_mission_urls(mission, args.config)
        listen_url = mission.mavlink.autopilot_url
        if args.listen is not None:  # an empty --listen is a bad URL, not the default
            check_url(args.listen, "--listen")
            listen_url = args.listen
        options = AutopilotOptions(
            listen_url=listen_url,
            lockstep=lockstep,
            speed=args.speed or 1.0,
            wait_rta_s=args.wait_rta
            if args.wait_rta is not None
            else (DEFAULT_LOCKSTEP_WAIT_S if lockstep else 0.0),
            result_path=Path(args.result) if args.result is not None else None,
            trace_path=Path(args.trace) if args.trace is not None else None,
            signing_key=signing_key_for(mission),
            busy_poll_s=args.busy_poll
            if args.busy_poll is not None
            else (lockstep_window_s() if lockstep else 0.0),
        )
        autopilot = MockAutopilot(mission, options)
    except (ConfigError, SigningError) as exc:
        log.error("%s", exc)
        return 2
    except (FixedWingError, OSError) as exc:
        log.error("%s", exc)
        return 1
    stopped_by: list[int] = []  # the signals that asked the flight to end

    def stop(signum: int, frame: object) -> None:
        stopped_by.append(signum)
        autopilot.request_stop()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop)
    # everything built so far lives as long as the process: keep it out of the collector's
    # scans, so that a full collection cannot stall a step and the exit does not walk it
    gc.collect()
    gc.freeze()
    log.info(
        "flying %s on %s (%s)",
        mission.name,
        options.listen_url,
        "lockstep" if lockstep else f"real time x{options.speed:g}",
    )
    if options.busy_poll_s > 0.0:
        log.info("busy polling for %g ms after each step is sent", options.busy_poll_s * 1000.0)
    result = autopilot.run()
    summary = {
        k: result[k] for k in ("scenario", "collision", "min_separation_m", "failsafe_events")
    }
    log.info("flight ended: %s", json.dumps(summary))
    code = stopped_early_code(stopped_by[0] if stopped_by else None, result, log)
    return 0 if code is None else code
