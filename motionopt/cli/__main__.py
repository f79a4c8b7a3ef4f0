"""``python -m motionopt.cli``: the ``motionopt`` command."""

import sys

from . import main

sys.exit(main())
