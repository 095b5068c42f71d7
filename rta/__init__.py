"""Run-time assurance for fixed-wing UAVs: the collision-cone CBF safety filter and its daemon."""

__all__: list[str] = []
