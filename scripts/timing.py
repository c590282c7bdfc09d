#!/usr/bin/env python
"""Table II: closed-form build-and-solve time.

Same as ``visfm experiment timing``; options: --config FILE, --set KEY=VALUE,
--jobs N, --scheduler tcp://HOST:PORT, --out DIR (default runs/timing),
--overwrite, --print-config.  Preset: configs/timing.yaml.

    python scripts/timing.py [options]
"""

from visfm_gtsam.cli.experiment import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("timing"))
