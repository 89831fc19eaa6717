"""Scores against ground truth: trajectories (ATE), coverage, echo accuracy."""
