"""The ``rta`` command line (DESIGN.md section 9).

Library code only gets loggers; this module configures logging and turns errors
into exit codes: 0 success, 1 the run itself failed, 2 bad usage or configuration, and
128 + the signal's number (130, 143) for a flight that SIGINT or SIGTERM ended early,
whose partial result is still written and printed (:mod:`rta.stop_signals`).
"""

import argparse
import gc
import json
import logging
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from fixedwing.errors import ConfigError, FixedWingError
from fixedwing.mission import FILTER_NAMES, Mission, advisories, load_mission
from mavio import SigningError
from rta.stop_signals import StopSignals

__all__ = ["main"]

log = logging.getLogger("rta")


def _mission(args: argparse.Namespace) -> Mission:
    """The mission file, with ``--filter`` applied; what it may not mean is logged."""
    mission = load_mission(args.config)
    if getattr(args, "filter", None):
        mission = mission.with_filter(args.filter)
    for note in advisories(mission):
        log.warning("%s: %s", args.config, note)
    return mission


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse a ``--result`` or ``--plot`` that cannot be written, before anything flies.

    Each must be a file of its own: neither may be the mission file, nor the other.
    """
    from sim_autopilot.metrics import check_distinct_paths, check_output_path

    if args.result is not None:
        check_output_path(args.result, "--result")
    if args.plot is not None:
        from rta.plot import check_plot_path

        check_plot_path(args.plot, "--plot")
    check_distinct_paths({"--config": args.config, "--result": args.result, "--plot": args.plot})


def _print_result(result: dict) -> int:
    """The result document on standard output; 1 (the run failed) if it cannot go there."""
    if sys.stdout is None:
        log.error("no standard output to print the result on")
        return 1
    try:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
        sys.stdout.flush()
    except OSError as exc:
        log.error("cannot print the result on standard output: %s", exc.strerror or exc)
        return 1
    return 0


def _cmd_sim(args: argparse.Namespace) -> int:
    from rta.sim.closed_loop import simulate
    from sim_autopilot.cli import check_mission_urls
    from sim_autopilot.metrics import write_result

    _check_outputs(args)
    mission = _mission(args)
    check_mission_urls(mission, args.config)
    plot = args.plot is not None
    # a signal ends the flight; one more while its result goes out is only recorded
    with StopSignals() as stop:
        run = simulate(mission, keep_steps=plot, keep_trace=plot, stop=stop.requested)
        if args.result is not None:
            write_result(run.result, args.result)
            log.info("result written to %s", args.result)
        if plot:
            from rta.plot import plot_flight

            if plot_flight(run.flight.mission, run.flight.trace(), run.result, args.plot):
                log.info("plot written to %s", args.plot)
        return _finish(stop, run.result)


def _finish(stop: StopSignals, result: dict) -> int:
    """Print ``result``; the exit code, 128 + the signal's number for a flight it cut short."""
    from sim_autopilot.cli import stopped_early_code

    early = stopped_early_code(stop.signum, result, log)
    code = _print_result(result)
    return early if early is not None and code == 0 else code


def _cmd_daemon(args: argparse.Namespace) -> int:
    import signal

    from mavio.busypoll import check_busy_poll
    from rta.daemon import DaemonOptions, RTADaemon
    from sim_autopilot.cli import check_mission_urls, check_url, signing_key_for

    try:
        busy_poll_s = check_busy_poll(args.busy_poll, "--busy-poll")
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    mission = _mission(args)
    check_mission_urls(mission, args.config)
    autopilot_url = mission.mavlink.rta_url
    if args.autopilot is not None:  # an empty --autopilot is a bad URL, not the default
        check_url(args.autopilot, "--autopilot")
        autopilot_url = args.autopilot
    if args.upstream is not None:
        check_url(args.upstream, "--upstream")
    daemon = RTADaemon(
        mission,
        DaemonOptions(
            autopilot_url=autopilot_url,
            log_dir=_log_dir(args.log_dir),
            signing_key=signing_key_for(mission),
            upstream_url=args.upstream,
            busy_poll_s=busy_poll_s,
        ),
    )
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: daemon.request_stop())
    # everything built so far lives as long as the process: keep it out of the
    # collector's scans, so a full collection cannot stall a setpoint for tens of ms
    gc.collect()
    gc.freeze()
    daemon.run()
    return 0


def _cmd_loopback(args: argparse.Namespace) -> int:
    from rta.loopback import LoopbackError, loopback_command
    from sim_autopilot.cli import check_mission_urls, signing_key_for

    _check_outputs(args)
    if args.log_dir is not None:
        _check_log_dir(args.log_dir)
    mission = _mission(args)
    check_mission_urls(mission, args.config)
    signing_key_for(mission)  # a bad key file is a usage error here, not a dead child
    with StopSignals() as stop:  # from here on a signal ends the flight, keeping its result
        try:
            result = loopback_command(
                mission,
                Path(args.result) if args.result is not None else None,
                Path(args.plot) if args.plot is not None else None,
                lockstep=_loopback_lockstep(args, mission),
                speed=args.speed,
                log_dir=Path(args.log_dir) if args.log_dir is not None else None,
                stop=stop,
                verbose=args.verbose,
            )
        except LoopbackError as exc:
            if not stop.requested():
                raise
            log.error("%s", exc)
            return stop.exit_code
    return _finish(stop, result)


def _log_dir(name: str) -> Path:
    """``--log-dir``'s folder; an empty name (an unset shell variable) is not "no logs"."""
    if not name:
        raise ConfigError("--log-dir: expected a folder, found an empty name")
    return Path(name)


def _check_log_dir(name: str) -> None:
    """Make ``rta loopback --log-dir``, or refuse it (exit 2) if no logs could go there."""
    log_dir = _log_dir(name)
    try:
        log_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--log-dir {log_dir}: cannot make the folder: {exc.strerror}") from exc
    if not os.access(log_dir, os.W_OK | os.X_OK):
        raise ConfigError(f"--log-dir {log_dir}: cannot write in this folder")


def _loopback_lockstep(args: argparse.Namespace, mission: Mission) -> bool:
    """Lockstep unless told otherwise: by ``--realtime``/``--speed`` or ``sim.lockstep: false``."""
    if args.speed is not None and not 0.0 < args.speed < math.inf:
        raise ConfigError(f"--speed needs a positive, finite factor, not {args.speed:g}")
    if args.lockstep and (args.realtime or args.speed is not None):
        raise ConfigError("--lockstep cannot be combined with --realtime or --speed")
    if args.lockstep:
        return True
    if args.realtime or args.speed is not None:
        return False
    return mission.sim.lockstep


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rta", description="Collision-cone CBF run-time assurance for fixed-wing UAVs."
    )
    parser.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="debug logging: every setpoint's answer and every new ADS-B track",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    sim = commands.add_parser("sim", help="closed loop in one process, no sockets")
    sim.add_argument("--config", required=True, help="mission YAML file")
    sim.add_argument("--filter", choices=FILTER_NAMES, help="overrides rta.filter")
    sim.add_argument("--result", help="write the result JSON here")
    sim.add_argument("--plot", help="write a figure of the flight here (needs matplotlib)")
    sim.set_defaults(run=_cmd_sim)

    daemon = commands.add_parser("daemon", help="the RTA service on a MAVLink link")
    daemon.add_argument("--config", required=True, help="mission YAML file")
    daemon.add_argument("--autopilot", help="link to the autopilot (default: mavlink.rta_url)")
    daemon.add_argument(
        "--upstream",
        help="inline mode: filter the SET_ATTITUDE_TARGET of an offboard controller on this "
        "link instead of the autopilot's ATTITUDE_TARGET",
    )
    daemon.add_argument(
        "--log-dir", default="rta-logs", help="telemetry and intervention logs (default rta-logs)"
    )
    daemon.add_argument(
        "--busy-poll",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="after input, read without blocking for this long before waiting again: "
        "for lockstep simulation or a spare CPU (default 0, off)",
    )
    daemon.set_defaults(run=_cmd_daemon)

    loop = commands.add_parser(
        "loopback", help="sim-autopilot and rta daemon as two processes on 127.0.0.1 UDP"
    )
    loop.add_argument("--config", required=True, help="mission YAML file")
    loop.add_argument("--filter", choices=FILTER_NAMES, help="overrides rta.filter")
    loop.add_argument("--result", help="write the autopilot's result JSON here")
    loop.add_argument("--plot", help="write a figure of the flight here (needs matplotlib)")
    pacing = loop.add_argument_group("pacing (default: sim.lockstep of the mission file)")
    pacing.add_argument("--lockstep", action="store_true", help="lockstep, whatever the file says")
    pacing.add_argument("--realtime", action="store_true", help="real time instead of lockstep")
    pacing.add_argument("--speed", type=float, help="real-time factor (implies --realtime)")
    loop.add_argument("--log-dir", help="keep both processes' logs here")
    loop.set_defaults(run=_cmd_loopback)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``rta`` command line; returns the process exit code."""
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        return args.run(args)
    except (ConfigError, SigningError) as exc:
        log.error("%s", exc)
        return 2
    except FixedWingError as exc:
        log.error("%s", exc)
        return 1
    except OSError as exc:  # e.g. a disk that filled up while the result was written
        log.error("%s", exc)
        return 1
    except KeyboardInterrupt:
        return 130
