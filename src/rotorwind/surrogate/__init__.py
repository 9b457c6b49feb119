"""Surrogates: datasets from the analytic models, the 2x20 tanh networks, training, export, load."""
