#!/usr/bin/env python
"""Fig. 4: errors per Levenberg-Marquardt iteration from the p2o and the o2o seed.

Same as ``visfm experiment lm_iterations``; options: --config FILE, --set KEY=VALUE,
--jobs N, --scheduler tcp://HOST:PORT, --out DIR (default runs/lm_iterations),
--overwrite, --print-config.  Preset: configs/lm_iterations.yaml.

    python scripts/lm_iterations.py [options]
"""

from visfm_gtsam.cli.experiment import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("lm_iterations"))
