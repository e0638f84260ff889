"""``python -m reinforce_edu.grading PATHS ...``: the grader without the ``reinforce-edu`` command."""

import sys

from .cli import main

sys.exit(main())
