"""Benchmarks that reproduce the paper's experiments (run as ``python -m benchmarks.table2``)."""
