"""The safe kinematic-level filter that gives backstepping its yaw-rate reference ``R*``.

Treats ``w = [A_T, Q, R]`` as the inputs, with ``v' = M(x) w`` (DESIGN.md section 2),
and solves the same kind of CBF-QP as the main filter over the obstacle barriers'
kinematic rows and the envelope's speed, pitch and altitude rows
(:func:`~rta.barriers.envelope.kinematic_envelope_rows`, with the main filter's
priorities and gains), inside the box ``A_T`` and ``Q`` limits and
``|R| <= g sin(phi_max) cos(theta) / V`` (a coordinated turn at the bank limit).
Its ``R`` is the yaw rate that keeps every object outside its cone if the aircraft
could produce it at once; the backstepped barrier then makes ``P`` steer ``R`` to
it. Because ``R`` is an input here, this filter can turn the aircraft sideways,
which the naive cone cannot; because it keeps the envelope, it turns when climbing
or slowing out of the cone would break a limit the main filter keeps.
"""

import numpy as np

from rta.barriers.base import AircraftKinematics, RowBlock
from rta.barriers.envelope import FlightEnvelope, kinematic_envelope_rows
from rta.filter.piqp_backend import PiqpSolver
from rta.filter.solve import StackedGains, StepSolution, solve_cbf_qp

__all__ = ["SafeYawRate"]


class SafeYawRate:
    """Compute ``R*`` for one step.

    Parameters
    ----------
    accel_mps2, pitch_rate_radps : tuple of float
        Bounds of ``A_T`` and ``Q``.
    envelope : FlightEnvelope
        The limits kept (speed, pitch, altitude rows) and the bank limit that bounds ``R``.
    weights : numpy.ndarray, shape (3,)
        Weights on ``(A_T, Q, R)``.
    slack_weight, gamma : float
        As in the main filter.
    max_obstacle_rows : int
        Most obstacle rows in one QP (``rta.max_barriers``).
    """

    def __init__(
        self,
        accel_mps2: tuple[float, float],
        pitch_rate_radps: tuple[float, float],
        envelope: FlightEnvelope,
        weights: np.ndarray,
        slack_weight: float,
        gamma: float,
        max_obstacle_rows: int,
    ) -> None:
        self.accel_mps2 = accel_mps2
        self.pitch_rate_radps = pitch_rate_radps
        self.envelope = envelope
        self.weights = weights
        self.slack_weight = slack_weight
        self._gammas = StackedGains(gamma, max_obstacle_rows, envelope.kinematic_row_gammas())
        self._solver = PiqpSolver()

    def solve(
        self, aircraft: AircraftKinematics, kinematic_rows: RowBlock, w_des: np.ndarray
    ) -> StepSolution:
        """Filter ``w_des = [A_T, Q, R_d]`` through the obstacles' kinematic rows.

        ``result.u[2]`` is ``R*`` (rad/s). The rows come from
        :meth:`~rta.barriers.obstacles.ObstacleEvaluation.kinematic`.
        """
        r_max = aircraft.max_yaw_rate_radps(self.envelope.bank_rad)
        w_min = np.array([self.accel_mps2[0], self.pitch_rate_radps[0], -r_max])
        w_max = np.array([self.accel_mps2[1], self.pitch_rate_radps[1], r_max])
        return solve_cbf_qp(
            self._solver,
            RowBlock.concat([kinematic_rows, kinematic_envelope_rows(aircraft, self.envelope)]),
            w_des,
            w_min,
            w_max,
            self.weights,
            self.slack_weight,
            self._gammas.of(len(kinematic_rows)),
        )
