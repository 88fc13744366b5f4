"""Sinks: ways to look at a run other than its files.

``fes_bench.sinks.rerun`` streams a run to the Rerun viewer (live, during the run) or records
it to an ``.rrd`` file; see ``docs/rerun.md``. Sinks only read recorded signals: physics and
controllers know nothing of them. Nothing is imported here so that ``import fes_bench`` never
pays for the Rerun SDK.
"""
