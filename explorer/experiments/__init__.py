"""Experiments: Monte-Carlo benchmarks, fault campaigns, c_X metrics, the oracle, plots."""
