"""``python -I -m reinforce_edu.grading PATHS ...``: the grader without the ``reinforce-edu`` command.

Without ``-I``, ``python -m`` puts the working folder first on ``sys.path``, so a ``numpy.py`` or a
``reinforce_edu/`` folder there (a student's folder, say) is imported as the grader's own code, as whoever runs
it.  By the time this file runs that may already have happened, so it refuses, with the safe commands, whenever
the working folder is on the path.
"""

import os
import sys

if not sys.flags.isolated and sys.path and os.path.abspath(sys.path[0] or ".") == os.getcwd():
    sys.exit("python -m reinforce_edu.grading: the working folder is first on sys.path, so files there could run "
             "as the grader's own code; run `reinforce-edu grade ...` or `python -I -m reinforce_edu.grading ...`")

from reinforce_edu.grading.cli import main  # noqa: E402 - only once the path is known to be safe

sys.exit(main())
