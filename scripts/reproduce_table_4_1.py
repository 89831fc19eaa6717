"""Regenerate Table 4.1 and Fig. 4.2 (in-plate points grid, 50 runs per strategy) in docs/results/.

    python scripts/reproduce_table_4_1.py [--runs N] [--workers N] [--scheduler ADDRESS]

Extra arguments go to `ugw benchmark`. Output: docs/results/table_4_1/{table.md, table.csv,
result.json, config.toml, fig_4_2.png}; every run's trace in runs/table_4_1/runs.jsonl.
"""

import sys

from reproduce_common import reproduce

if __name__ == "__main__":
    sys.exit(reproduce("table_4_1", "inplate", "fig_4_2.png", sys.argv[1:]))
