"""The exploration engine, wired from injected parts (sensor, localizer, maps, planner, mover)."""
