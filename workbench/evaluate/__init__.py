"""Benchmarks, synthetic ground truth and peers run side by side."""
