"""Benchmarks of robustsets against its peers (never part of the tests)."""
