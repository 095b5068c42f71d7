"""Benchmark harness of issue 4: filter step, daemon latency, ingestion, simulation speed.

Run it through ``scripts/bench.py`` (``python scripts/bench.py --help``). One module per
measurement, all writing plain dictionaries that :mod:`bench.report` turns into
``docs/benchmarks.md`` and ``docs/benchmarks.json``:

=====================  ==========================================================
module                 what it measures
=====================  ==========================================================
``bench.filter_step``  ``SafetyFilter.step`` against traffic-table and nearby size,
                       and the cost of each piece of one step
``bench.solvers``      the same CBF-QPs solved by PIQP, the closed form and others
``bench.scaling``      step time against active barriers and table size, and a plot
``bench.daemon``       ``rta daemon`` latency and ADS-B ingestion over UDP loopback,
                       measured by the separate probe of ``bench.probe``
``bench.simspeed``     ``rta sim`` and lockstep ``rta loopback`` as multiples of
                       real time
``bench.profiling``    py-spy (or cProfile) profiles reduced to top-function tables
=====================  ==========================================================

Library code is only called, never changed.
"""

__all__: list[str] = []
