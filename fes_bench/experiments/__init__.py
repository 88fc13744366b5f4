"""Experiments built from runs: the tremor frequency sweep."""
