"""Filter names and what each one puts into the QP (``rta.filter`` / ``--filter``).

=========================  ===========================  ===========================
name                       barrier per object           yaw-rate reference ``R*``
=========================  ===========================  ===========================
``none``                   none (command passes,        -
                           clipped to the input box)
``c3bf``                   naive collision cone         - (no backstepping)
``c3bf-backstep``          cone, backstepped            safe kinematic-level filter
``c3bf-backstep-nominal``  cone, backstepped            nominal ``R_d`` (seed variant)
``molnar``                 Molnar et al., backstepped   safe kinematic-level filter
=========================  ===========================  ===========================

Every filter except ``none`` also keeps the flight-envelope rows. ``c3bf-backstep``'s
safe reference sees threats with no gap between them as one (:mod:`rta.filter.clusters`);
``molnar``'s, the seed authors' baseline, sees every object on its own.
"""

from dataclasses import dataclass
from typing import Literal

from fixedwing.mission import RTA
from rta.barriers.c3bf import CollisionCone
from rta.barriers.molnar import MolnarBarrier
from rta.barriers.obstacles import ObstacleFamily

__all__ = ["FilterPolicy", "policy_for"]

YawReference = Literal["none", "safe", "nominal"]


@dataclass(frozen=True)
class FilterPolicy:
    """How one named filter builds its rows.

    Attributes
    ----------
    name : str
        The filter's name.
    barrier : ObstacleFamily or None
        The obstacle barrier; ``None`` means no filtering.
    yaw_reference : {"none", "safe", "nominal"}
        Where ``R*`` of the backstepping comes from (``"none"``: not backstepped).
    backstep_scale : float
        ``lambda`` (cone) or ``mu_e`` (Molnar).
    merges_threats : bool
        The safe reference sees threats with no gap between them as one
        (:mod:`rta.filter.clusters`).
    """

    name: str
    barrier: ObstacleFamily | None
    yaw_reference: YawReference
    backstep_scale: float
    merges_threats: bool = False


def policy_for(rta: RTA) -> FilterPolicy:
    """The policy of ``rta.filter`` with the scales and look-ahead of ``rta``."""
    cone = CollisionCone()
    table: dict[str, FilterPolicy] = {
        "none": FilterPolicy("none", None, "none", rta.lambda_),
        "c3bf": FilterPolicy("c3bf", cone, "none", rta.lambda_),
        "c3bf-backstep": FilterPolicy(
            "c3bf-backstep", cone, "safe", rta.lambda_, merges_threats=True
        ),
        "c3bf-backstep-nominal": FilterPolicy(
            "c3bf-backstep-nominal", cone, "nominal", rta.lambda_
        ),
        "molnar": FilterPolicy(
            "molnar", MolnarBarrier(rta.molnar_lookahead_s), "safe", rta.molnar_mu
        ),
    }
    return table[rta.filter]
