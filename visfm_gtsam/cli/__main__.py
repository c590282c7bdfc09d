"""``python -m visfm_gtsam.cli``: the ``visfm`` command."""

import sys

from .main import main

sys.exit(main())
