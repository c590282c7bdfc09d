#!/usr/bin/env python
"""Fig. 3 with accelerometer bias (9x9 solvers).

Same as ``visfm experiment integration_time_bias``; options: --config FILE, --set KEY=VALUE,
--jobs N, --scheduler tcp://HOST:PORT, --out DIR (default runs/integration_time_bias),
--overwrite, --print-config.  Preset: configs/integration_time_bias.yaml.

    python scripts/integration_time_bias.py [options]
"""

from visfm_gtsam.cli.experiment import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("integration_time_bias"))
