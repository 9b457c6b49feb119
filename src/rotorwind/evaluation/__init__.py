"""Evaluation: the paper's cases end to end, metrics, tables, figures, Monte Carlo, benchmark."""
