"""Objects with no gap between them, seen as one by the safe kinematic reference.

The collision cone of one object points its row at the nearest way out of that
cone. Two intruders side by side, whose collision spheres overlap (a formation,
a pair straddling the path), leave no gap to fly through, and their nearest ways
out point at each other: the left one's row asks for a right turn, the right
one's for a left turn. The kinematic filter that gives backstepping its ``R*``
(:mod:`rta.filter.kinematic`) then finds no yaw rate that holds both rows, and
its least-violating compromise is no turn at all, while up or down is the last
way out each row can agree on. With the way up blocked by the ceiling (or down
by the floor) that compromise flew `c3bf-backstep` into one of a pair met head-on
10 m below the ceiling, with 30 m of descent free (the encounter audit of
2026-12-25, design notes).

:func:`merge_overlapping` replaces each such group, for the kinematic reference
only, by one sphere that contains all of its members from now to the time the
aircraft passes them, so the reference sees one cone and turns one way around
all of them. The main filter's rows stay one per object: safety is still judged
on every member. A group is formed from spheres only (a tower's cylinder has no
sphere to merge), by pairs whose collision spheres overlap both now and at the
later of the two objects' closest approaches to the aircraft (within the
horizon): the squared distance between two objects in constant-velocity motion
is convex in time, so they overlap at every instant in between as well. The
spheres' radii already hold the aircraft's radius and the margin, so overlapping
spheres leave no gap the aircraft may use. A group whose enclosing sphere the
aircraft is already inside is left as its members: there the nearest way out of
each member is what the reference must follow.

The enclosing sphere is larger than the union of its members (a wall of five
intruders 35 m apart becomes one sphere of about 100 m radius), so the reference
may turn further than the members alone would need; it never turns less.
"""

import numpy as np

from rta.barriers.base import AircraftKinematics
from rta.barriers.relative import ObjectSet, row_dot

__all__ = ["merge_overlapping"]

_MIN_CLOSING_SQ = 1e-12


def merge_overlapping(
    aircraft: AircraftKinematics, objects: ObjectSet, horizon_s: float
) -> ObjectSet | None:
    """``objects`` with every group of overlapping spheres as one enclosing sphere.

    Parameters
    ----------
    aircraft : AircraftKinematics
        The own aircraft's position and velocity (NED, m and m/s).
    objects : ObjectSet
        The selected objects, soonest in reach first (:func:`rta.filter.nearby.select_nearby`).
    horizon_s : float
        Latest closest approach considered (s): ``rta.horizon_s``.

    Returns
    -------
    ObjectSet or None
        None when no group formed (use ``objects`` as they are). Otherwise one entry
        per group, at the place of its soonest member, named ``"a+b+..."``, with the
        group's mean velocity; ungrouped objects unchanged.
    """
    if len(objects) < 2:
        return None
    centre = objects.position_ned_m
    radius = objects.radius_m
    apart = centre[:, None, :] - centre[None, :, :]
    reach_sq = (radius[:, None] + radius[None, :]) ** 2
    sphere = ~objects.cylinder
    linked = ((apart * apart).sum(axis=2) < reach_sq) & sphere[:, None] & sphere[None, :]
    np.fill_diagonal(linked, False)
    if not linked.any():  # the common case, decided before the times are computed
        return None
    velocity = objects.velocity_ned_mps
    p = centre - aircraft.position_ned_m
    v = velocity - aircraft.velocity_ned_mps
    closest_s = np.clip(-row_dot(p, v) / np.maximum(row_dot(v, v), _MIN_CLOSING_SQ), 0.0, horizon_s)
    until_s = np.maximum(closest_s[:, None], closest_s[None, :])
    later = apart + (velocity[:, None, :] - velocity[None, :, :]) * until_s[:, :, None]
    linked &= (later * later).sum(axis=2) < reach_sq
    if not linked.any():
        return None
    groups = [
        g
        for g in _connected_groups(linked)
        if len(g) == 1 or not _inside_enclosure(aircraft, objects, g, until_s)
    ]
    if all(len(g) == 1 for g in groups):
        return None
    return ObjectSet.concat([_enclosure(objects, g, until_s) for g in groups])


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


def _enclosing_sphere(
    objects: ObjectSet, group: np.ndarray, until_s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre (m), velocity (m/s) and radius (m) of a sphere holding ``group`` until it is passed.

    The centre moves with the members' mean velocity. A member's distance from it
    is the norm of a linear function of time, so its largest value over ``[0, T]``
    is at an end: ``T`` is the group's latest closest approach.
    """
    centre = objects.position_ned_m[group]
    velocity = objects.velocity_ned_mps[group]
    mean_centre = centre.mean(axis=0)
    mean_velocity = velocity.mean(axis=0)
    end_s = float(until_s[np.ix_(group, group)].max())
    offset_now = centre - mean_centre
    offset_end = offset_now + (velocity - mean_velocity) * end_s
    reach = np.maximum(
        np.sqrt(row_dot(offset_now, offset_now)), np.sqrt(row_dot(offset_end, offset_end))
    )
    return mean_centre, mean_velocity, float((reach + objects.radius_m[group]).max())


def _inside_enclosure(
    aircraft: AircraftKinematics, objects: ObjectSet, group: np.ndarray, until_s: np.ndarray
) -> bool:
    """Whether the aircraft is inside the enclosing sphere of ``group`` now."""
    centre, _, radius = _enclosing_sphere(objects, group, until_s)
    offset = centre - aircraft.position_ned_m
    return float(offset @ offset) <= radius * radius


def _enclosure(objects: ObjectSet, group: np.ndarray, until_s: np.ndarray) -> ObjectSet:
    """``group`` as one object: itself when alone, else its enclosing sphere."""
    if len(group) == 1:
        return objects.take(group)
    centre, velocity, radius = _enclosing_sphere(objects, group, until_s)
    return ObjectSet.spheres(
        ("+".join(objects.names[i] for i in group),),
        centre[None, :],
        velocity[None, :],
        np.array([radius]),
    )
