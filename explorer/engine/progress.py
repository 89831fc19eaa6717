"""The progress line of a run: the share of the plate mapped against the whole plate.

In simulation the share is the coverage of the true plate; in the lab it is the in-plate
area over the stated plate's area. tqdm's ETA extrapolates the rate of that share, so it
is a guess that grows near the end, where each metre adds less. The travelled distance,
the measurements and the cap explorer.max_distance follow the time.
"""

from __future__ import annotations

from typing import Any

#: the bar counts the share in these many units (0.1 % steps)
UNITS = 1000


class CoverageBar:
    """A tqdm bar of a share in [0, 1]; a no-op when disabled."""

    def __init__(self, label: str, cap_m: float, enabled: bool = True) -> None:
        from tqdm import tqdm

        self.cap_m = cap_m
        self._bar: Any = tqdm(total=UNITS, disable=not enabled, leave=False, desc=label,
                              bar_format="{desc} {percentage:5.1f} % |{bar:20}| "
                                         "[{elapsed}<{remaining}]{postfix}")

    def update(self, share: float, distance_m: float, measurements: int,
               extra: str = "") -> None:
        """Show `share` of the plate, the distance so far of the cap, and `measurements`."""
        units = min(UNITS, max(0, round(share * UNITS)))
        tail = f", {extra}" if extra else ""
        self._bar.set_postfix_str(f"{distance_m:.2f} of ≤ {self.cap_m:g} m, "
                                  f"{measurements} measurements{tail}", refresh=False)
        self._bar.update(units - self._bar.n)

    def close(self) -> None:
        """Clear the line (the summary follows)."""
        self._bar.close()
