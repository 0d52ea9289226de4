"""``python -m trainer.kinematic``: see ``cli.py``."""

import sys

from .cli import main

sys.exit(main())
