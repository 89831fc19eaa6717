"""First-echo accuracy of every detector on simulated pulse-echo records.

Random sensor positions on the default 1.7 × 1.0 m plate, at least --margin from every edge;
the simulator's defaults: noise 20 dB below the strongest echo's peak, second-order echoes
and crosstalk on, S0 at 20 % of A0. Prints one JSON line per detector:
{"detector", "default", "median_abs_error_m", "share_within_3cm", "share_no_echo", ...}
(`ugw_slam.evaluation.echo_accuracy.detector_accuracy`).

    python scripts/echo_accuracy.py --positions 500 --seed 0 [--fs 500e3]
    python scripts/echo_accuracy.py --set simulation.velocity_scale=1.03   # model mismatch

The true propagation is the [simulation] keys velocity_scale, thickness,
transducer_center_shift, transducer_bandwidth and attenuation_db_per_m; the detector's model
the [propagation] keys (e.g. the `calibration.toml` of `ugw calibrate` through --config):

    python scripts/echo_accuracy.py --set simulation.thickness=0.005 \
        --set simulation.transducer_center_shift=-0.1 --set simulation.transducer_bandwidth=0.6
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib

from ugw_slam.core.config import Config
from ugw_slam.evaluation.echo_accuracy import detector_accuracy


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--positions", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fs", type=float, default=None, help="sampling rate [Hz]")
    parser.add_argument("--margin", type=float, default=0.15, help="distance to edges [m]")
    parser.add_argument("--config", default=None, help="TOML configuration file")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override a config value, e.g. simulation.velocity_scale=1.03")
    args = parser.parse_args(argv)
    config = Config.from_toml(args.config) if args.config else Config()
    if args.fs is not None:
        config = config.replace(**{"signal.sampling_rate": args.fs})
    for item in args.set:
        key, _, value = item.partition("=")
        config = config.replace(**{key: tomllib.loads(f"v = {value}")["v"]})
    for row in detector_accuracy(config, args.positions, args.seed, args.margin):
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
