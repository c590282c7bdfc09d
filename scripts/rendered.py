#!/usr/bin/env python
"""Table I / Fig. 5: closed forms, refinements and VIO on front-end tracks of rendered sequences.

Same as ``visfm experiment rendered``; options: --config FILE, --set KEY=VALUE,
--jobs N, --scheduler tcp://HOST:PORT, --out DIR (default runs/rendered),
--overwrite, --print-config.  Preset: configs/rendered.yaml.

    python scripts/rendered.py [options]
"""

from visfm_gtsam.cli.experiment import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("rendered"))
