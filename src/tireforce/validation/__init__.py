"""Validation of the estimator against the simulator's truth: metrics, plots, perturbed
vehicles for the sensitivity cases, the run over scenarios and cases, and the report."""
