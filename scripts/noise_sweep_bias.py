#!/usr/bin/env python
"""Fig. 2 with accelerometer bias (9x9 solvers).

Same as ``visfm experiment noise_sweep_bias``; options: --config FILE, --set KEY=VALUE,
--jobs N, --scheduler tcp://HOST:PORT, --out DIR (default runs/noise_sweep_bias),
--overwrite, --print-config.  Preset: configs/noise_sweep_bias.yaml.

    python scripts/noise_sweep_bias.py [options]
"""

from visfm_gtsam.cli.experiment import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("noise_sweep_bias"))
