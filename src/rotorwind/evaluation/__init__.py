"""Evaluation library: the paper's cases end to end, metrics, bounds, tables, Monte Carlo
aggregate, benchmark.  The experiment drivers live in `rotorwind.experiments`."""
