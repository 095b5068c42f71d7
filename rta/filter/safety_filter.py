"""The safety filter: nearby objects and the envelope in, a checked command out.

One :meth:`SafetyFilter.step` per setpoint:

1. evaluate the Dubins model at the current state (:class:`AircraftKinematics`);
2. select the objects within the horizon (:mod:`rta.filter.nearby`);
3. evaluate the obstacle barrier on all of them at once; for backstepping filters,
   find ``R*`` (the safe kinematic-level filter, for ``c3bf-backstep`` with threats
   that leave no gap between them seen as one, :mod:`rta.filter.clusters`; or the
   nominal ``R_d``) and its rate, and backstep the obstacle rows;
4. add the flight-envelope rows and solve the CBF-QP (:mod:`rta.filter.solve`).

The result is always finite and inside the input box. It is never the unfiltered
command passed on silently: ``status`` says whether the desired command already
satisfied every row (``"pass"``), was filtered (``"solved"``) or came from the
fallback (``"fallback"``, reported infeasible), and the ``none`` filter says
``"unfiltered"``.
"""

import math
from dataclasses import dataclass, field
from itertools import compress
from typing import NamedTuple

import numpy as np

from fixedwing.mission import Mission
from rta.barriers.backstep import YawRateReference, backstep
from rta.barriers.base import AircraftKinematics, BarrierRow, RowBlock
from rta.barriers.envelope import ENVELOPE_ROW_NAMES, FlightEnvelope, envelope_rows
from rta.barriers.obstacles import ObstacleEvaluation
from rta.barriers.relative import ObjectSet, ObjectState
from rta.filter.clusters import TurnPerformance, merge_threats
from rta.filter.kinematic import SafeYawRate
from rta.filter.nearby import Selection, TrafficSnapshot, select_nearby
from rta.filter.piqp_backend import PiqpSolver
from rta.filter.policy import FilterPolicy, policy_for
from rta.filter.qp import clip_to_box
from rta.filter.solve import StackedGains, StepSolution, solve_cbf_qp

__all__ = ["FilterSettings", "FilterResult", "SafetyFilter"]

_MAX_REFERENCE_GAP_S = 1.0


@dataclass(frozen=True)
class FilterSettings:
    """Everything the filter needs, in SI units, derived once from the mission.

    Attributes
    ----------
    policy : FilterPolicy
        The named filter.
    u_min, u_max : numpy.ndarray, shape (3,)
        Input box for ``[A_T, P, Q]`` (m/s^2, rad/s, rad/s).
    weights : numpy.ndarray, shape (3,)
        Diagonal of ``W``.
    slack_weight, gamma : float
        ``rho`` and the obstacle rows' class-K gain (1/s).
    envelope : FlightEnvelope
        The envelope rows' limits and the bank and pitch rows' class-K gain.
    traffic_radius_m : float
        Collision radius for ADS-B traffic: assumed traffic radius + own radius + margin.
    static_objects : ObjectSet
        Map obstacles with their collision radii.
    horizon_s : float
        Look-ahead of :func:`rta.filter.nearby.select_nearby`.
    max_barriers : int
        Most obstacle rows in one QP.
    """

    policy: FilterPolicy
    u_min: np.ndarray
    u_max: np.ndarray
    weights: np.ndarray
    slack_weight: float
    gamma: float
    envelope: FlightEnvelope
    traffic_radius_m: float
    static_objects: ObjectSet = field(default_factory=lambda: ObjectSet.of([]))
    horizon_s: float = 60.0
    max_barriers: int = 64

    @classmethod
    def from_mission(cls, mission: Mission) -> "FilterSettings":
        """Settings for ``mission`` (its ``rta``, ``vehicle`` and ``obstacles`` sections)."""
        rta = mission.rta
        vehicle = mission.vehicle
        limits = vehicle.limits
        pad = vehicle.radius_m + rta.margin_m
        static = []
        for i, ob in enumerate(mission.obstacles):
            if ob.kind == "sphere":
                static.append(
                    ObjectState(
                        f"obstacle-{i}",
                        np.array(ob.center_ned_m, dtype=float),
                        np.zeros(3),
                        ob.radius_m + pad,
                    )
                )
            else:
                static.append(
                    ObjectState(
                        f"obstacle-{i}",
                        np.array([ob.center_ne_m[0], ob.center_ne_m[1], 0.0]),
                        np.zeros(3),
                        ob.radius_m + pad,
                        kind="cylinder",
                        top_m=ob.top_m,
                    )
                )
        u_min, u_max = vehicle.input_box()
        return cls(
            policy=policy_for(rta),
            u_min=u_min,
            u_max=u_max,
            weights=np.array(rta.weights, dtype=float),
            slack_weight=rta.slack_weight,
            gamma=rta.gamma,
            envelope=FlightEnvelope(
                speed_mps=tuple(limits.speed_mps),
                bank_rad=math.radians(limits.bank_deg),
                pitch_rad=math.radians(limits.pitch_deg),
                altitude_m=tuple(limits.altitude_m),
                altitude_lookahead_s=rta.altitude_lookahead_s,
                attitude_gamma=rta.attitude_gamma,
                limit_gamma=rta.envelope_gamma,
            ),
            traffic_radius_m=rta.traffic_radius_m + pad,
            static_objects=ObjectSet.of(static),
            horizon_s=rta.horizon_s,
            max_barriers=rta.max_barriers,
        )


class FilterResult(NamedTuple):
    """The outcome of one filter step.

    Attributes
    ----------
    u : numpy.ndarray, shape (3,)
        Command ``[A_T, P, Q]``: finite, inside the input box.
    u_des : numpy.ndarray, shape (3,)
        The desired command as received.
    rows : RowBlock
        Every row that entered the QP (obstacles first, then the envelope).
    slack : numpy.ndarray, shape (m,)
        Relaxation per row (units of its ``h`` per second).
    infeasible : bool
        Some row could not hold inside the input box.
    violated : bool
        The aircraft is already inside some object's collision sphere.
    intervened : bool
        The command differs from the clipped desired command.
    status : {"unfiltered", "pass", "solved", "fallback"}
        How ``u`` was obtained (see the module docstring).
    solve_time_s : float
        Time spent in the QP solver this step, both filters (s).
    yaw_rate_ref_radps : float or None
        ``R*`` of the backstepping, if any.
    dropped : int
        Objects within the horizon left out because of ``rta.max_barriers``.
    binding : numpy.ndarray, shape (m,), bool
        Rows that hold with equality or are relaxed: the barriers that shaped ``u``.
    """

    u: np.ndarray
    u_des: np.ndarray
    rows: RowBlock
    slack: np.ndarray
    infeasible: bool
    violated: bool
    intervened: bool
    status: str
    solve_time_s: float
    yaw_rate_ref_radps: float | None
    dropped: int
    binding: np.ndarray

    @property
    def active_rows(self) -> tuple[BarrierRow, ...]:
        """The binding rows."""
        return tuple(self.rows[i] for i in np.flatnonzero(self.binding))

    @property
    def inside(self) -> tuple[str, ...]:
        """Names of the rows whose object the aircraft is inside (the ``violated`` rows)."""
        return tuple(compress(self.rows.names, self.rows.violated.tolist()))


class SafetyFilter:
    """The C3BF-QP safety filter for one aircraft.

    Parameters
    ----------
    settings : FilterSettings
        Derived from the mission with :meth:`FilterSettings.from_mission`.
    """

    def __init__(self, settings: FilterSettings) -> None:
        self.settings = settings
        self._solver = PiqpSolver()
        s = settings
        self._kinematic = SafeYawRate(
            accel_mps2=(float(s.u_min[0]), float(s.u_max[0])),
            pitch_rate_radps=(float(s.u_min[2]), float(s.u_max[2])),
            envelope=s.envelope,
            weights=s.weights[[0, 2, 1]],
            slack_weight=s.slack_weight,
            gamma=s.gamma,
            max_obstacle_rows=s.max_barriers,
        )
        self._last_reference: tuple[float, float] | None = None
        #: The groups of objects the safe reference saw as one at the last step (.clusters).
        self._groups: tuple[frozenset[str], ...] = ()
        self._turn = TurnPerformance(s.envelope.bank_rad, float(s.u_max[1]))
        self._largest_input = np.maximum(np.abs(s.u_min), np.abs(s.u_max))
        self._gammas = StackedGains(s.gamma, s.max_barriers, s.envelope.row_gammas())

    @classmethod
    def from_mission(cls, mission: Mission) -> "SafetyFilter":
        """The filter named by ``mission.rta.filter``."""
        return cls(FilterSettings.from_mission(mission))

    def step(
        self,
        t_s: float,
        x: np.ndarray,
        u_des: np.ndarray,
        yaw_rate_des_radps: float | None,
        traffic: TrafficSnapshot,
    ) -> FilterResult:
        """Filter one desired command.

        Parameters
        ----------
        t_s : float
            Time of the state (s, any epoch that increases); used for ``dR*/dt``.
        x : numpy.ndarray, shape (7,)
            Own state ``[n, e, d, phi, theta, psi, V]``.
        u_des : numpy.ndarray, shape (3,)
            Desired ``[A_T, P, Q]``.
        yaw_rate_des_radps : float or None
            The nominal controller's desired yaw rate ``R_d`` (rad/s); None when it
            has none (a setpoint that flags it ignored): the aircraft's present
            coordinated yaw rate, no wish to change the turn.
        traffic : TrafficSnapshot
            ADS-B traffic predicted to ``t_s``.
        """
        s = self.settings
        u_des = np.asarray(u_des, dtype=float)
        if s.policy.barrier is None:
            u = clip_to_box(u_des, s.u_min, s.u_max)
            return FilterResult(
                u,
                u_des,
                RowBlock.empty(),
                np.zeros(0),
                False,
                False,
                False,
                "unfiltered",
                0.0,
                None,
                0,
                np.zeros(0, dtype=bool),
            )
        aircraft = AircraftKinematics.from_state(x)
        selection = select_nearby(
            aircraft, traffic, s.traffic_radius_m, s.static_objects, s.horizon_s, s.max_barriers
        )
        obstacles = None
        if len(selection.objects):
            obstacles = s.policy.barrier.evaluate(aircraft, selection.objects)
        reference = None
        solve_time = 0.0
        if s.policy.yaw_reference != "none":
            if yaw_rate_des_radps is None:
                yaw_rate_des_radps = aircraft.yaw_rate_radps
            if s.policy.yaw_reference == "safe" and obstacles is not None:
                w_des = np.array([u_des[0], u_des[2], yaw_rate_des_radps])
                kinematic = self._safe_reference(aircraft, selection, obstacles, w_des)
                value = float(kinematic.u[2])
                solve_time += kinematic.solve_time_s
            else:
                value = self._reachable_yaw_rate(float(yaw_rate_des_radps), aircraft)
            reference = YawRateReference(value, self._reference_rate(t_s, value, aircraft))
        rows = envelope_rows(aircraft, s.envelope)
        if obstacles is not None:
            obstacle_rows = obstacles.dynamic()
            if reference is not None:
                obstacle_rows = backstep(
                    obstacle_rows, reference, s.policy.backstep_scale, aircraft
                )
            rows = RowBlock.concat([obstacle_rows, rows])
        step = solve_cbf_qp(
            self._solver,
            rows,
            u_des,
            s.u_min,
            s.u_max,
            s.weights,
            s.slack_weight,
            self.row_gammas(len(rows) - len(ENVELOPE_ROW_NAMES)),
        )
        return FilterResult(
            u=step.u,
            u_des=u_des,
            rows=rows,
            slack=step.slack,
            infeasible=step.infeasible,
            violated=bool(rows.violated.any()),
            intervened=step.intervened,
            status=step.status,
            solve_time_s=solve_time + step.solve_time_s,
            yaw_rate_ref_radps=None if reference is None else reference.value_radps,
            dropped=selection.dropped,
            binding=step.binding,
        )

    def row_gammas(self, obstacle_rows: int) -> np.ndarray:
        """Class-K gain (1/s) of each row of a step with ``obstacle_rows`` obstacle rows.

        The obstacle rows first (``gamma``), then the envelope's eight
        (:meth:`FlightEnvelope.row_gammas`), as :meth:`step` stacks them. A read-only
        view; ``obstacle_rows`` is at most ``rta.max_barriers``.
        """
        return self._gammas.of(obstacle_rows)

    def _safe_reference(
        self,
        aircraft: AircraftKinematics,
        selection: Selection,
        obstacles: ObstacleEvaluation,
        w_des: np.ndarray,
    ) -> StepSolution:
        """The safe kinematic filter's solution, whose ``u[2]`` is ``R*``.

        For a policy that merges threats (:mod:`rta.filter.clusters`): only when the
        objects' own rows cannot all hold, or a group was merged at the last step (so
        that a merge, once made, lasts while its members stay linked). Where the rows
        can hold, each object's own nearest way out is kept, which a merged sphere,
        larger than its members, would overrule (a pair 58 m apart that a 7 m climb
        cleared was merged into a 60 m turn). Both QPs' time is counted.
        """
        merges = self.settings.policy.merges_threats
        own = None
        if not merges or not self._groups:
            own = self._kinematic.solve(aircraft, obstacles.kinematic(), w_des)
            if not merges or not own.infeasible:
                return own
        merge = merge_threats(
            aircraft, selection.objects, self.settings.horizon_s, self._turn, self._groups
        )
        self._groups = merge.groups
        if merge.objects is None:
            if own is None:  # a held merge that ended: the objects' own rows after all
                own = self._kinematic.solve(aircraft, obstacles.kinematic(), w_des)
            return own
        rows = self.settings.policy.barrier.evaluate(aircraft, merge.objects).kinematic()
        merged = self._kinematic.solve(aircraft, rows, w_des)
        if own is None:
            return merged
        return merged._replace(solve_time_s=merged.solve_time_s + own.solve_time_s)

    def _reachable_yaw_rate(self, value: float, aircraft: AircraftKinematics) -> float:
        """``R_d`` (rad/s) within the coordinated yaw rate at the bank limit.

        The seed's backstepping tracks ``R_d`` itself: one the aircraft cannot fly (an
        autopilot's 1e30) made every backstepped row unsatisfiable, and the step went
        out infeasible with about the desired command on a collision course. A
        non-finite one is the aircraft's present yaw rate (no wish to change the turn).
        """
        if not math.isfinite(value):
            return aircraft.yaw_rate_radps
        r_max = aircraft.max_yaw_rate_radps(self.settings.envelope.bank_rad)
        return min(max(value, -r_max), r_max)

    def _reference_rate(self, t_s: float, value: float, aircraft: AircraftKinematics) -> float:
        """``dR*/dt`` as a backward difference, clipped to what the aircraft can follow."""
        last, self._last_reference = self._last_reference, (t_s, value)
        if last is None or not 0.0 < t_s - last[0] <= _MAX_REFERENCE_GAP_S:
            return 0.0
        rate = (value - last[1]) / (t_s - last[0])
        reachable = abs(aircraft.yaw_rate_drift) + float(
            np.abs(aircraft.yaw_rate_input) @ self._largest_input
        )
        return min(max(rate, -reachable), reachable)
