"""``python -m lsss_opt.cli``."""

import sys

from ._main import main

sys.exit(main())
