"""Studies built on the estimators: sensitivities, budgets (one command each in scripts/)."""
