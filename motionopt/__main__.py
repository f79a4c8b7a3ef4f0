"""``python -m motionopt``: the ``motionopt`` command."""

import sys

from .cli import main

sys.exit(main())
