#!/usr/bin/env python
"""Fig. 2: closed-form errors vs tracking noise.

Same as ``visfm experiment noise_sweep``; options: --config FILE, --set KEY=VALUE,
--jobs N, --scheduler tcp://HOST:PORT, --out DIR (default runs/noise_sweep),
--overwrite, --print-config.  Preset: configs/noise_sweep.yaml.

    python scripts/noise_sweep.py [options]
"""

from visfm_gtsam.cli.experiment import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("noise_sweep"))
