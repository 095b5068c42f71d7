"""Figures of one flight, after the seed paper's Fig. 3: paths in 3-D, barriers, inputs.

:func:`plot_flight` draws, for the trace of one flight (``Flight.trace()``):

(a) the own path, the desired path, the traffic paths and the static obstacles in
    3-D (east, north, altitude), with the closest approach to each object marked;
(b) the collision-cone barrier ``h(t)`` of every object (sign-preserving log
    scale, so the zero crossing stays visible), and the separation to each object
    with its collision radius;
(c) the applied inputs ``A_T``, ``P``, ``Q`` against the nominal ``u_des``.

:func:`barrier_traces` computes the barrier values and separations from the trace
alone, so they can be tested without drawing. matplotlib is imported inside
:func:`plot_flight` only: the module imports without it.
"""

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fixedwing import dubins
from fixedwing.errors import ConfigError
from fixedwing.mission import CylinderObstacle, Mission
from fixedwing.path import WaypointPath
from rta.barriers.c3bf import cone_value
from sim_autopilot.metrics import check_output_path
from sim_autopilot.world import World

__all__ = ["ObjectTrace", "barrier_traces", "plot_flight"]

log = logging.getLogger("rta.plot")

_INTERVENTION_TOL = 1e-6
_MATPLOTLIB_MISSING = "plotting needs matplotlib: pip install 'c3bf-rta[plot]'"


def check_plot_path(path: str | Path, option: str = "--plot") -> None:
    """Raise :class:`ConfigError` before a flight if its figure could not be written to ``path``.

    The folder must be writable (:func:`sim_autopilot.metrics.check_output_path`),
    matplotlib installed, and the file type one it writes (by the suffix; none: PNG).
    """
    check_output_path(path, option)
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError as exc:
        raise ConfigError(f"{option} {path}: {_MATPLOTLIB_MISSING}") from exc
    suffix = Path(path).suffix.lstrip(".").lower()
    supported = FigureCanvasBase.get_supported_filetypes()
    if suffix and suffix not in supported:
        raise ConfigError(
            f"{option} {path}: matplotlib cannot write .{suffix} files; "
            f"use one of {', '.join('.' + s for s in sorted(supported))}"
        )


@dataclass(frozen=True)
class ObjectTrace:
    """One object seen from the own aircraft at every sample of a trace.

    Attributes
    ----------
    name : str
        Object name as in the result file (``"icao-A10001"``, ``"obstacle-0"``).
    label : str
        Short label for legends (callsign, ``"sphere 0"``, ``"cylinder 0"``).
    kind : {"traffic", "sphere", "cylinder"}
        What the object is.
    h : numpy.ndarray, shape (N,)
        Collision-cone barrier ``p.v + |v| sqrt(|p|^2 - r^2)`` (m^2/s); the range
        rate ``p.v / |p|`` (m/s) where the aircraft is inside the collision radius,
        as :func:`rta.barriers.c3bf.cone_value` defines it.
    separation_m : numpy.ndarray, shape (N,)
        Ground-truth separation (m): centre distance for spheres and traffic,
        clearance plus both radii for cylinders (as in the result file).
    position_ned_m : numpy.ndarray, shape (N, 3)
        The object's point nearest in the barrier's geometry (m, NED): the centre
        for spheres and traffic, the axis point at the own altitude (clamped to
        the top) for cylinders.
    radius_m : float
        The object's true radius ``r_obs`` (m).
    collision_radius_m : float
        ``r = r_obs + r_uav + margin`` used in ``h`` (m).
    contact_radius_m : float
        ``r_obs + r_uav`` (m): a separation below it is a collision.
    """

    name: str
    label: str
    kind: str
    h: np.ndarray
    separation_m: np.ndarray
    position_ned_m: np.ndarray
    radius_m: float
    collision_radius_m: float
    contact_radius_m: float

    @property
    def closest_index(self) -> int:
        """Sample of the smallest separation."""
        return int(np.argmin(self.separation_m))


def barrier_traces(mission: Mission, trace: dict[str, np.ndarray]) -> list[ObjectTrace]:
    """Collision-cone barrier and separation of every object along a flight trace.

    Per object ``p = p_obs - p_uav`` and ``v = v_obs - v_uav``, with the own
    velocity ``V R_nb e1`` from the state and the traffic velocity from
    ``mission.traffic``; ``r = radius_m + vehicle.radius_m + rta.margin_m`` with the
    object's true radius (the filter assumes ``rta.traffic_radius_m`` for traffic).
    For a vertical cylinder below its top, ``p`` and ``v`` are projected onto the
    north-east plane; above its top the barrier is the 3-D one to the top's centre,
    as the filter's :mod:`rta.barriers.relative` does.

    Parameters
    ----------
    mission : Mission
        The flown mission (traffic, obstacles, vehicle radius, margin).
    trace : dict of numpy.ndarray
        ``Flight.trace()``: ``t_s`` (N,) in s, ``x`` (N, 7) states
        ``[n, e, d, phi, theta, psi, V]`` (m, rad, m/s), ``traffic_ned_m`` (N, K, 3)
        traffic positions (m, NED).

    Returns
    -------
    list of ObjectTrace
        Traffic first, then obstacles, in the order of the result's ``per_object``.
    """
    t_s = np.asarray(trace["t_s"], dtype=float)
    x = np.asarray(trace["x"], dtype=float).reshape(-1, 7)
    traffic_ned_m = np.asarray(trace["traffic_ned_m"], dtype=float).reshape(len(t_s), -1, 3)
    own_ned_m = x[:, 0:3]
    own_v_ned_mps = np.array([dubins.velocity_ned(state) for state in x]).reshape(-1, 3)
    world = World(mission)
    own_r_m = mission.vehicle.radius_m
    pad_m = own_r_m + mission.rta.margin_m
    separation_m = np.array(
        [world.clearances_m(t, pos) for t, pos in zip(t_s, own_ned_m, strict=True)]
    )
    separation_m = separation_m.reshape(len(t_s), -1) + world.radii_m + own_r_m

    objects: list[ObjectTrace] = []
    for k, (aircraft, truth) in enumerate(zip(mission.traffic, world.traffic, strict=True)):
        position = traffic_ned_m[:, k, :]
        p = position - own_ned_m
        v = np.asarray(aircraft.velocity_ned_mps, dtype=float) - own_v_ned_mps
        r = aircraft.radius_m + pad_m
        h = cone_value(p, v, r)[0]
        objects.append(
            ObjectTrace(
                world.names[k],
                truth.callsign,
                "traffic",
                h,
                separation_m[:, k],
                position,
                aircraft.radius_m,
                r,
                aircraft.radius_m + own_r_m,
            )
        )
    for j, obstacle in enumerate(mission.obstacles):
        column = len(mission.traffic) + j
        r = obstacle.radius_m + pad_m
        if obstacle.kind == "sphere":
            position = np.tile(np.asarray(obstacle.center_ned_m, dtype=float), (len(t_s), 1))
            h = cone_value(position - own_ned_m, -own_v_ned_mps, r)[0]
        else:
            position, h = _cylinder_barrier(obstacle, r, own_ned_m, own_v_ned_mps)
        objects.append(
            ObjectTrace(
                world.names[column],
                f"{obstacle.kind} {j}",
                obstacle.kind,
                h,
                separation_m[:, column],
                position,
                obstacle.radius_m,
                r,
                obstacle.radius_m + own_r_m,
            )
        )
    return objects


def _cylinder_barrier(
    obstacle: CylinderObstacle, r: float, own_ned_m: np.ndarray, own_v_ned_mps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest axis points (N, 3) and ``h`` (N,) of a vertical cylinder."""
    top_ned = np.array([obstacle.center_ne_m[0], obstacle.center_ne_m[1], -obstacle.top_m])
    below = -own_ned_m[:, 2] < obstacle.top_m
    p = top_ned - own_ned_m
    v = -own_v_ned_mps
    p[below, 2] = 0.0
    v[below, 2] = 0.0
    positions = np.tile(top_ned, (len(own_ned_m), 1))
    positions[below, 2] = own_ned_m[below, 2]
    return positions, cone_value(p, v, r, below)[0]


def plot_flight(
    mission: Mission,
    trace: dict[str, np.ndarray],
    result: dict,
    path: str | Path,
    steps: Sequence | None = None,
) -> bool:
    """Draw one flight and save the figure to ``path``.

    Parameters
    ----------
    mission : Mission
        The flown mission (waypoints, traffic, obstacles, radii, margin, limits).
    trace : dict of numpy.ndarray
        ``Flight.trace()`` at every setpoint: ``t_s`` (N,) in s; ``x`` (N, 7) states
        ``[n, e, d, phi, theta, psi, V]`` (m NED, rad, m/s); ``u`` and ``u_des``
        (N, 3) applied and nominal ``[A_T, P, Q]`` (m/s^2, rad/s, rad/s);
        ``traffic_ned_m`` (N, K, 3) traffic positions (m NED).
    result : dict
        The flight's result document (DESIGN.md section 8), for the title.
    path : str or pathlib.Path
        Output file; the format follows the extension (``.png``, ``.pdf``, ``.svg``,
        any format matplotlib supports).
    steps : sequence of rta.filter.safety_filter.FilterResult, optional
        The filter's outcome at every setpoint (``simulate(..., keep_steps=True)``),
        aligned with ``trace``; infeasible steps are then marked on the inputs.

    Returns
    -------
    bool
        Whether the figure was written: not for a flight stopped before its first
        setpoint (an empty trace), which is logged instead.

    Raises
    ------
    RuntimeError
        matplotlib is not installed.
    ValueError
        ``steps`` is not aligned with the trace.
    """
    if not len(trace["t_s"]):
        log.warning("no plot written to %s: the flight was stopped before its first setpoint", path)
        return False
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise RuntimeError(_MATPLOTLIB_MISSING) from exc

    t_s = np.asarray(trace["t_s"], dtype=float)
    if steps is not None and len(steps) != len(t_s):
        raise ValueError(
            f"steps has {len(steps)} entries, expected one per trace sample ({len(t_s)})"
        )
    objects = barrier_traces(mission, trace)

    fig = plt.figure(figsize=(16, 10), layout="constrained")
    grid = fig.add_gridspec(5, 3, width_ratios=(1.25, 0.08, 1))  # column 1: room for labels
    ax3d = fig.add_subplot(grid[:, 0], projection="3d")
    ax_h = fig.add_subplot(grid[0, 2])
    ax_sep = fig.add_subplot(grid[1, 2], sharex=ax_h)
    ax_u = [fig.add_subplot(grid[2 + i, 2], sharex=ax_h) for i in range(3)]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    object_colours = {o.name: colours[(i + 1) % len(colours)] for i, o in enumerate(objects)}

    _draw_paths(ax3d, mission, trace, objects, object_colours)
    _draw_barriers(ax_h, ax_sep, t_s, objects, object_colours)
    _draw_inputs(ax_u, mission, trace, steps)
    ax_u[-1].set_xlabel("time (s)")
    for ax in (ax_h, ax_sep, *ax_u[:-1]):
        ax.tick_params(labelbottom=False)
    fig.suptitle(_title(result), fontsize=13)
    try:
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return True


def _title(result: dict) -> str:
    """``scenario, filter, collision, min separation`` for the figure's title."""
    collision = "COLLISION" if result.get("collision") else "no collision"
    separation = result.get("min_separation_m")
    clearance = result.get("min_clearance_m")
    parts = [
        f"{result.get('scenario', '?')}",
        f"filter {result.get('filter', '?')}",
        collision,
    ]
    if separation is not None:
        parts.append(f"min separation {separation:.1f} m (clearance {clearance:.1f} m)")
    return "  |  ".join(parts)


def _enu(ned: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """East, north, altitude (m) of NED points of shape (..., 3)."""
    return ned[..., 1], ned[..., 0], -ned[..., 2]


def _desired_path(mission: Mission, t_s: np.ndarray) -> np.ndarray:
    """The mission's reference position (N, 3) over the flight's times (m, NED)."""
    path = WaypointPath(np.array(mission.mission.waypoints_ned_m), mission.mission.speed_mps)
    return np.array([path.reference(t)[0] for t in t_s]).reshape(-1, 3)


def _draw_paths(ax, mission: Mission, trace: dict, objects: list[ObjectTrace], colours) -> None:
    """Panel (a): own, desired and traffic paths, obstacles, closest approaches."""
    x = np.asarray(trace["x"], dtype=float).reshape(-1, 7)
    own = x[:, 0:3]
    ax.plot(*_enu(_desired_path(mission, trace["t_s"])), "k--", lw=1.0, label="desired path")
    ax.plot(*_enu(own), color="C0", lw=2.0, label="own aircraft")
    ax.scatter(*_enu(own[0]), color="C0", marker="o", s=30)
    traffic = np.asarray(trace["traffic_ned_m"], dtype=float).reshape(len(own), -1, 3)
    obstacles = iter(mission.obstacles)
    for k, obj in enumerate(objects):
        colour = colours[obj.name]
        i = obj.closest_index
        label = f"{obj.label} (closest {obj.separation_m[i]:.1f} m at {trace['t_s'][i]:.1f} s)"
        if obj.kind == "traffic":
            ax.plot(*_enu(traffic[:, k, :]), color=colour, lw=1.5, label=f"traffic {label}")
            ax.scatter(*_enu(traffic[0, k, :]), color=colour, marker="o", s=30)
            _wire_sphere(ax, obj.position_ned_m[i], obj.radius_m, colour, None)
        elif obj.kind == "sphere":
            next(obstacles)
            _wire_sphere(ax, obj.position_ned_m[i], obj.radius_m, colour, label)
        else:
            _wire_cylinder(ax, next(obstacles), colour, label)
        ax.plot(*_enu(np.array([own[i], obj.position_ned_m[i]])), color=colour, ls=":", lw=1.5)
        ax.scatter(*_enu(own[i]), color=colour, marker="x", s=60)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("altitude (m)")
    ax.set_title("(a) paths (dots: start; x and dotted line: closest approach)", fontsize=10)
    _box_aspect(ax)
    ax.legend(loc="upper left", fontsize=8)


def _box_aspect(ax) -> None:
    """Box proportional to the data, but no side below a quarter of the longest."""
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(6))
    spans = np.array([np.ptp(ax.get_xlim3d()), np.ptp(ax.get_ylim3d()), np.ptp(ax.get_zlim3d())])
    spans = np.maximum(spans, 0.25 * spans.max())
    ax.set_box_aspect(spans / spans.max(), zoom=1.05)


def _wire_sphere(ax, centre_ned: np.ndarray, radius_m: float, colour, label) -> None:
    """A wireframe sphere of ``radius_m`` (m) about a NED centre."""
    az, el = np.meshgrid(np.linspace(0, 2 * math.pi, 25), np.linspace(0, math.pi, 13))
    east = centre_ned[1] + radius_m * np.cos(az) * np.sin(el)
    north = centre_ned[0] + radius_m * np.sin(az) * np.sin(el)
    up = -centre_ned[2] + radius_m * np.cos(el)
    ax.plot_wireframe(east, north, up, color=colour, lw=0.5, alpha=0.6, label=label)


def _wire_cylinder(ax, obstacle: CylinderObstacle, colour, label) -> None:
    """A wireframe vertical cylinder from the ground (altitude 0) up to ``top_m``."""
    az, up = np.meshgrid(np.linspace(0, 2 * math.pi, 25), np.linspace(0.0, obstacle.top_m, 8))
    east = obstacle.center_ne_m[1] + obstacle.radius_m * np.cos(az)
    north = obstacle.center_ne_m[0] + obstacle.radius_m * np.sin(az)
    ax.plot_wireframe(east, north, up, color=colour, lw=0.5, alpha=0.7, label=label)


def _draw_barriers(ax_h, ax_sep, t_s: np.ndarray, objects: list[ObjectTrace], colours) -> None:
    """Panel (b): ``h(t)`` on a symmetric log scale; separation against the radii."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter, SymmetricalLogLocator

    if not objects:
        ax_h.text(0.5, 0.5, "no objects", transform=ax_h.transAxes, ha="center")
        return
    peak = max(float(np.max(np.abs(o.h))) for o in objects)
    for obj in objects:
        colour = colours[obj.name]
        ax_h.plot(t_s, obj.h, color=colour, lw=1.2, label=obj.label)
        ax_sep.plot(t_s, obj.separation_m, color=colour, lw=1.2, label=obj.label)
        ax_sep.axhline(obj.collision_radius_m, color=colour, ls="--", lw=0.8)
        ax_sep.axhline(obj.contact_radius_m, color=colour, ls=":", lw=0.8)
    linthresh = max(1.0, 1e-4 * peak)
    low = min(-10.0 * linthresh, 2.0 * min(float(np.min(o.h)) for o in objects))
    high = max(10.0 * linthresh, 2.0 * max(float(np.max(o.h)) for o in objects))
    ax_h.axhline(0.0, color="k", lw=0.8)
    ax_h.axhspan(low, 0.0, color="red", alpha=0.07)
    ax_h.set_yscale("symlog", linthresh=linthresh, linscale=2.0)
    ax_h.set_ylim(low, high)
    decades = math.log10(high / linthresh) + math.log10(-low / linthresh)
    ax_h.yaxis.set_major_locator(
        SymmetricalLogLocator(linthresh=linthresh, base=100.0 if decades > 6 else 10.0)
    )
    ax_h.set_ylabel("h (m$^2$/s)\nsymlog")
    ax_h.set_title(
        "(b) collision-cone barrier h(t) (red: h < 0, unsafe) and separation", fontsize=10
    )
    ax_h.legend(loc="upper right", fontsize=8)
    ax_sep.set_yscale("log")
    ax_sep.yaxis.set_major_formatter(ScalarFormatter())
    ax_sep.yaxis.set_minor_formatter(NullFormatter())
    ax_sep.set_ylabel("separation (m)\n-- r, ··· r$_{obs}$+r$_{uav}$")
    ax_sep.grid(True, which="both", alpha=0.3)
    ax_h.grid(True, alpha=0.3)


def _draw_inputs(axes, mission: Mission, trace: dict, steps: Sequence | None) -> None:
    """Panel (c): applied inputs against the nominal ones; shaded where they differ."""
    t_s = np.asarray(trace["t_s"], dtype=float)
    u = np.asarray(trace["u"], dtype=float).reshape(-1, 3)
    u_des = np.asarray(trace["u_des"], dtype=float).reshape(-1, 3)
    scale = (1.0, 180.0 / math.pi, 180.0 / math.pi)
    labels = ("A$_T$ (m/s$^2$)", "P (deg/s)", "Q (deg/s)")
    limits = mission.vehicle.limits
    span = np.subtract(limits.input_max, limits.input_min)
    intervened = np.any(np.abs(u - u_des) > _INTERVENTION_TOL * span, axis=1)
    infeasible = (
        np.array([bool(s.infeasible) for s in steps], dtype=bool) if steps is not None else None
    )
    for j, ax in enumerate(axes):
        ax.plot(t_s, u_des[:, j] * scale[j], color="0.5", lw=1.0, ls="--", label="u_des")
        ax.plot(t_s, u[:, j] * scale[j], color="C0", lw=1.2, label="u applied")
        _shade(ax, t_s, intervened, "C1", "filter intervenes" if j == 0 else None)
        if infeasible is not None:
            _shade(ax, t_s, infeasible, "red", "infeasible step" if j == 0 else None)
        ax.set_ylabel(labels[j])
        ax.grid(True, alpha=0.3)
    axes[0].set_title("(c) inputs: applied vs nominal", fontsize=10)
    axes[0].legend(loc="upper right", fontsize=8, ncols=4)


def _shade(ax, t_s: np.ndarray, mask: np.ndarray, colour, label) -> None:
    """Shade the time intervals where ``mask`` is true."""
    if not np.any(mask):
        return
    dt = float(np.median(np.diff(t_s))) if len(t_s) > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(int), [0]))))
    for start, stop in zip(edges[0::2], edges[1::2], strict=True):
        ax.axvspan(t_s[start], t_s[stop - 1] + dt, color=colour, alpha=0.15, lw=0, label=label)
        label = None
