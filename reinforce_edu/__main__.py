"""``python -m reinforce_edu train ...``: the same as the ``reinforce-edu`` command."""

import sys

from .cli import main

sys.exit(main())
