"""Threats with no gap between them, seen as one by the safe kinematic reference.

The collision cone of one object points its row at the nearest way out of that
cone. Two intruders side by side whose collision spheres leave no gap where the
aircraft meets them (a formation, a pair straddling the path), have nearest ways
out that point at each other: the left one's row asks for a right turn, the right
one's for a left turn. The kinematic filter that gives backstepping its ``R*``
(:mod:`rta.filter.kinematic`) then finds no yaw rate that holds both rows, and its
least-violating compromise is no turn at all, while up or down is the last way out
each row can agree on. With the way up blocked by the ceiling (or down by the
floor) that compromise flew ``c3bf-backstep`` into one of a pair met head-on 10 m
below the ceiling, with 30 m of descent free (the encounter audit of 2026-12-25,
design notes).

:func:`merge_threats` looks at each sphere where the aircraft will meet it: its
*miss vector* ``m = p + v tau``, the relative position at the closest approach
``tau`` on the present courses (within the horizon). An object is a threat when
``|m| < r``: the aircraft is inside its cone. To clear it the aircraft must move
its own miss point out of the disk of radius ``r`` about ``m``. Two spheres whose
disks overlap, ``|m_i - m_j| < r_i + r_j``, leave no gap between them, and a group
of such spheres that holds a threat is replaced, for the kinematic reference only,
by one sphere whose disk holds all of theirs: centred on the mean miss vector,
with radius ``max |m_k - m_mean| + r_k``, moving with the mean relative velocity.
The reference then sees one cone and turns one way around the whole group. The
main filter's rows stay one per object: safety is still judged on every member.

- Traffic that is no threat is never merged (a formation in trail passing 80 m
  abeam: merged by a first version, whose enclosing sphere of the whole line made
  the aircraft climb 47 m for nothing).
- Two intruders abreast at different speeds meet the aircraft at different times,
  but their miss vectors still straddle it: they merge (the first version merged
  only spheres that overlapped in space, and missed them).
- Two objects merged into one group at the last step stay linked until their disks
  are :data:`STICKY_REACH` times their reach apart: miss vectors move with the
  aircraft's own turn, and a group that formed and parted at alternate steps at the
  threshold made the roll rate bang-bang and the aircraft collide (the re-audit).
- Towers (cylinders) are not merged, and nor is a group whose merged sphere the
  aircraft is already inside: there each member's own nearest way out is what the
  reference must follow.
- A group is not merged for the first time once it is too close to be turned around:
  when its mean closest approach is sooner than the time to roll to the bank limit and
  move the miss point sideways by the merged radius at that bank's lateral
  acceleration. A pair parting at 0.3 m/s that the aircraft was already passing between
  on the members' own rows was merged 4 s before it, and the late turn around the
  group's 58 m sphere passed one of them at 1.7 m where the rows alone kept 13.4 m.

The merged disk is larger than the union of its members, so the reference may turn
further than the members alone would need; it never turns less.
"""

import math
from typing import NamedTuple

import numpy as np

from rta.barriers.base import AircraftKinematics
from rta.barriers.relative import ObjectSet, row_dot

__all__ = ["STICKY_REACH", "Merge", "TurnPerformance", "merge_threats"]

#: Two objects of one group at the last step stay linked up to this multiple of ``r_i + r_j``.
STICKY_REACH = 1.25
_MIN_CLOSING_SQ = 1e-12
_G_MPS2 = 9.81


class TurnPerformance(NamedTuple):
    """How fast the aircraft can move its path sideways: bank limit and roll rate.

    Attributes
    ----------
    bank_rad : float
        Bank limit (rad).
    roll_rate_radps : float
        Largest roll rate (rad/s).
    """

    bank_rad: float
    roll_rate_radps: float

    def time_to_move_s(self, distance_m: float) -> float:
        """Time (s) to roll to the bank limit, then move ``distance_m`` sideways.

        At the bank limit the lateral acceleration is ``g tan(bank)``; the roll-in is
        counted whole, without the little it moves the aircraft.
        """
        lateral_mps2 = _G_MPS2 * math.tan(self.bank_rad)
        return self.bank_rad / self.roll_rate_radps + math.sqrt(2.0 * distance_m / lateral_mps2)


class Merge(NamedTuple):
    """What :func:`merge_threats` found.

    Attributes
    ----------
    objects : ObjectSet or None
        The objects for the kinematic reference, each group as one sphere at the
        place of its soonest member (named ``"a+b+..."``); None when no group formed.
    groups : tuple of frozenset of str
        The names of each group merged, for the next step's :data:`STICKY_REACH`.
    """

    objects: ObjectSet | None
    groups: tuple[frozenset[str], ...]


_NONE = Merge(None, ())


def merge_threats(
    aircraft: AircraftKinematics,
    objects: ObjectSet,
    horizon_s: float,
    turn: TurnPerformance,
    groups_before: tuple[frozenset[str], ...] = (),
) -> Merge:
    """``objects`` with every group of threats with no gap between them as one sphere.

    Parameters
    ----------
    aircraft : AircraftKinematics
        The own aircraft's position and velocity (NED, m and m/s).
    objects : ObjectSet
        The selected objects, soonest in reach first (:func:`rta.filter.nearby.select_nearby`).
    horizon_s : float
        Latest closest approach considered (s): ``rta.horizon_s``.
    turn : TurnPerformance
        How fast the aircraft can move its miss point sideways.
    groups_before : tuple of frozenset of str
        :attr:`Merge.groups` of the last step.
    """
    if len(objects) < 2:
        return _NONE
    sphere = ~objects.cylinder
    p = objects.position_ned_m - aircraft.position_ned_m
    v = objects.velocity_ned_mps - aircraft.velocity_ned_mps
    closest_s = np.clip(-row_dot(p, v) / np.maximum(row_dot(v, v), _MIN_CLOSING_SQ), 0.0, horizon_s)
    miss = p + v * closest_s[:, None]
    radius = objects.radius_m
    threat = sphere & (row_dot(miss, miss) < radius * radius)
    if not threat.any():  # the common case, decided before the pairs are looked at
        return _NONE
    apart = miss[:, None, :] - miss[None, :, :]
    apart_sq = (apart * apart).sum(axis=2)
    reach_sq = (radius[:, None] + radius[None, :]) ** 2
    linked = apart_sq < reach_sq
    names = objects.names
    # the group each object was merged into at the last step, -1 for none
    before = np.full(len(objects), -1)
    if groups_before:
        group_of = {name: k for k, group in enumerate(groups_before) for name in group}
        before = np.array([group_of.get(name, -1) for name in names])
        together = (before[:, None] == before[None, :]) & (before[:, None] >= 0)
        linked |= together & (apart_sq < STICKY_REACH**2 * reach_sq)
    linked &= sphere[:, None] & sphere[None, :]
    np.fill_diagonal(linked, False)
    if not linked.any():
        return _NONE
    out, merged_names = [], []
    for group in _connected_groups(linked):
        if len(group) > 1 and threat[group].any():
            merged = _merged_sphere(aircraft, objects, group, miss, v, closest_s)
            held = before[group][before[group] >= 0]
            if merged is not None and (
                len(held) > len(set(held.tolist()))  # two members were one group before
                or float(closest_s[group].mean()) >= turn.time_to_move_s(merged.radius_m[0])
            ):
                out.append(merged)
                merged_names.append(frozenset(names[i] for i in group))
                continue
        out.extend(objects.take(np.array([i])) for i in group)
    if not merged_names:
        return _NONE
    return Merge(ObjectSet.concat(out), tuple(merged_names))


def _connected_groups(linked: np.ndarray) -> list[np.ndarray]:
    """Connected groups of the symmetric boolean matrix ``linked``, ordered by first member."""
    unseen = np.ones(len(linked), dtype=bool)
    groups = []
    for first in range(len(linked)):
        if not unseen[first]:
            continue
        members = np.zeros(len(linked), dtype=bool)
        members[first] = True
        frontier = members.copy()
        while frontier.any():
            frontier = linked[frontier].any(axis=0) & ~members
            members |= frontier
        unseen &= ~members
        groups.append(np.flatnonzero(members))
    return groups


def _merged_sphere(
    aircraft: AircraftKinematics,
    objects: ObjectSet,
    group: np.ndarray,
    miss: np.ndarray,
    velocity: np.ndarray,
    closest_s: np.ndarray,
) -> ObjectSet | None:
    """One sphere whose miss disk holds the group's, or None if the aircraft is inside it.

    It moves with the members' mean relative velocity and is placed so that at their
    mean closest approach its relative position is their mean miss vector.
    """
    mean_miss = miss[group].mean(axis=0)
    offset = miss[group] - mean_miss
    radius = float((np.sqrt(row_dot(offset, offset)) + objects.radius_m[group]).max())
    mean_velocity = velocity[group].mean(axis=0)
    relative = mean_miss - mean_velocity * float(closest_s[group].mean())
    if float(relative @ relative) <= radius * radius:
        return None
    return ObjectSet.spheres(
        ("+".join(objects.names[i] for i in group),),
        (aircraft.position_ned_m + relative)[None, :],
        (aircraft.velocity_ned_mps + mean_velocity)[None, :],
        np.array([radius]),
    )
