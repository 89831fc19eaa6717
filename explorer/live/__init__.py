"""The live loop: the exploration engine on the hardware adapters (or their twins)."""

from explorer.engine.result import FAULT_STOPS, STOP_INTERRUPTED
from explorer.live.lab import lab_adapters, lawnmower_goals, plate_goals
from explorer.live.parts import LiveAdapters, LiveOptions
from explorer.live.run import LiveResult, LiveRun

__all__ = ["FAULT_STOPS", "LiveAdapters", "LiveOptions", "LiveResult", "LiveRun",
           "STOP_INTERRUPTED", "lab_adapters", "lawnmower_goals", "plate_goals"]
