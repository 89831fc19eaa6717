"""Autonomous exploration: planning, the engine, the simulated world, live runs, experiments."""
