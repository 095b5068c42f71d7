"""The ``rta`` command line (DESIGN.md section 9).

Library code only gets loggers; this module configures logging and turns errors
into exit codes: 0 success, 1 the run itself failed, 2 bad usage or configuration.
"""

import argparse
import json
import logging
import sys
from collections.abc import Sequence

from fixedwing.errors import ConfigError, FixedWingError
from fixedwing.mission import FILTER_NAMES, Mission, load_mission

__all__ = ["main"]

log = logging.getLogger("rta")


def _mission(args: argparse.Namespace) -> Mission:
    mission = load_mission(args.config)
    if getattr(args, "filter", None):
        mission = mission.with_filter(args.filter)
    return mission


def _cmd_sim(args: argparse.Namespace) -> int:
    from rta.sim.closed_loop import simulate
    from sim_autopilot.metrics import write_result

    mission = _mission(args)
    run = simulate(mission, keep_steps=bool(args.plot))
    if args.result:
        write_result(run.result, args.result)
        log.info("result written to %s", args.result)
    if args.plot:
        from rta.plot import plot_flight

        plot_flight(run.flight.mission, run.flight.trace(), run.result, args.plot)
        log.info("plot written to %s", args.plot)
    json.dump(_summary(run.result), sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


def _summary(result: dict) -> dict:
    keys = (
        "scenario",
        "filter",
        "collision",
        "min_separation_m",
        "min_clearance_m",
        "max_path_deviation_m",
        "rms_path_deviation_m",
        "control_effort",
        "infeasible_steps",
        "rta_missed_steps",
        "failsafe_events",
    )
    return {k: result.get(k) for k in keys}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rta", description="Collision-cone CBF run-time assurance for fixed-wing UAVs."
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    commands = parser.add_subparsers(dest="command", required=True)

    sim = commands.add_parser("sim", help="closed loop in one process, no sockets")
    sim.add_argument("--config", required=True, help="mission YAML file")
    sim.add_argument("--filter", choices=FILTER_NAMES, help="overrides rta.filter")
    sim.add_argument("--result", help="write the result JSON here")
    sim.add_argument("--plot", help="write a figure of the flight here (needs matplotlib)")
    sim.set_defaults(run=_cmd_sim)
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
    except ConfigError as exc:
        log.error("%s", exc)
        return 2
    except FixedWingError as exc:
        log.error("%s", exc)
        return 1
    except KeyboardInterrupt:
        return 130
