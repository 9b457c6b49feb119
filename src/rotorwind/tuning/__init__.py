"""Tuning studies of the estimators' free constants on the tuning set (docs/tuning.md)."""
