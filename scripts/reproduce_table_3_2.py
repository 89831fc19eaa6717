"""Regenerate Table 3.2 and Fig. 3.11 (occupancy grid, 50 runs per strategy) in docs/results/.

    python scripts/reproduce_table_3_2.py [--runs N] [--workers N] [--scheduler ADDRESS]

Extra arguments go to `ugw benchmark`. Output: docs/results/table_3_2/{table.md, table.csv,
result.json, config.toml, fig_3_11.png}; every run's trace in runs/table_3_2/runs.jsonl.
"""

import sys

from reproduce_common import reproduce

if __name__ == "__main__":
    sys.exit(reproduce("table_3_2", "occupancy", "fig_3_11.png", sys.argv[1:]))
