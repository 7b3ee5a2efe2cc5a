"""Hypothesis profiles: ``ci`` (derandomised, so a failure in CI reproduces with the same
examples on any machine, and no example database) is chosen by ``HYPOTHESIS_PROFILE=ci``,
which `make test` (and so `.ci/run`) sets; `HYPOTHESIS_PROFILE=default` draws fresh examples
each run."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
