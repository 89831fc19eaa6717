"""Planning: frontiers, utility, motion and the goal-selection strategies.

Importing the package registers every built-in strategy in `STRATEGIES`.
"""

from explorer.planning import pathgain, strategies  # noqa: F401
