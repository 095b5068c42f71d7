"""The CBF-QP safety filter: object selection, QP build and solve, checked commands."""

from rta.filter.nearby import TrafficSnapshot
from rta.filter.safety_filter import FilterResult, FilterSettings, SafetyFilter

__all__ = ["FilterResult", "FilterSettings", "SafetyFilter", "TrafficSnapshot"]
