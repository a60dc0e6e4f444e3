"""Judging controllers: the run loop, per-run metrics, and the paper's evaluation protocol."""
