"""Shared test configuration: Hypothesis profiles.

Two profiles are registered:

``ci`` (the default, and what CI uses)
    ``derandomize=True`` -- every run draws the same examples, so a run is
    reproducible and never flaky; ``max_examples=30`` (individual tests may
    ask for fewer when one example is expensive); ``deadline=None`` (two
    shared CI cores make per-example timing meaningless -- the pytest timeout
    bounds the run instead); ``print_blob=True`` (a failure prints the blob to
    reproduce it with ``@reproduce_failure``); no example database.
``thorough``
    Not derandomized, ``max_examples=1000``: a long random search for a
    developer's machine.  The statistical tests budget their false-failure
    probability for up to 1000 examples per test (see
    ``tests/properties.py``), so even this profile fails a correct
    implementation with probability below 1e-6 per test.

Select a profile with the environment variable
``REINFORCE_EDU_HYPOTHESIS_PROFILE`` (or ``HYPOTHESIS_PROFILE``), for example
``REINFORCE_EDU_HYPOTHESIS_PROFILE=thorough pytest tests/test_properties.py``.
Without either, ``ci`` is loaded, whether or not ``CI=true`` is set.

The tests directory is put on ``sys.path`` so that test modules can import
the shared helpers (``helpers``, ``properties``, ``broken_implementations``; the Hypothesis strategies are
the public module :mod:`reinforce_edu.strategies`)
whichever pytest import mode is used.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: Upper bound on the examples a test runs under any registered profile (the statistical budget assumes it).
MAX_EXAMPLES_ANY_PROFILE = 1000

settings.register_profile(
    "ci",
    derandomize=True,
    max_examples=30,
    deadline=None,
    print_blob=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "thorough",
    derandomize=False,
    max_examples=MAX_EXAMPLES_ANY_PROFILE,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

PROFILES = ("ci", "thorough")
_requested = os.environ.get("REINFORCE_EDU_HYPOTHESIS_PROFILE") or os.environ.get("HYPOTHESIS_PROFILE") or "ci"
if _requested not in PROFILES:
    raise ValueError(
        f"unknown Hypothesis profile {_requested!r} (from REINFORCE_EDU_HYPOTHESIS_PROFILE / HYPOTHESIS_PROFILE); "
        f"valid profiles are {PROFILES}"
    )
settings.load_profile(_requested)
