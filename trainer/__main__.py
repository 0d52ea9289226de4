"""``python -m trainer``: see ``trainer/cli.py``."""

import os
import sys

# torch's OpenMP threads (libgomp) spin ~300,000 rounds after every parallel region before they
# sleep, taking a core from MuJoCo's threads between the policy's small forward passes; 10,000
# gave the full training loop +17 % here (docs/benchmarks.md). Read when torch loads, so set
# before any import of it; a value the user set wins.
os.environ.setdefault("GOMP_SPINCOUNT", "10000")

from .cli import main  # noqa: E402

sys.exit(main())
