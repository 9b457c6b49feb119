"""The shipped Hydra configs (pkg://rotorwind.conf); YAML only, no code."""
