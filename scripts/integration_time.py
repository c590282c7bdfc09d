#!/usr/bin/env python
"""Fig. 3: closed-form errors vs integration time.

Same as ``visfm experiment integration_time``; options: --config FILE, --set KEY=VALUE,
--jobs N, --scheduler tcp://HOST:PORT, --out DIR (default runs/integration_time),
--overwrite, --print-config.  Preset: configs/integration_time.yaml.

    python scripts/integration_time.py [options]
"""

from visfm_gtsam.cli.experiment import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("integration_time"))
