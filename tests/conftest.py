"""Shared test setup: headless plotting.

The order in which the suite's two workers take the test files is
pytest-xdist's (``--dist loadfile`` in pyproject.toml): from version 3.8 it
hands out the files with the most tests first, whatever the collection
order, so a hook here that sorted the long system walks first had no
effect.  pyproject.toml says what one run with that order gave.
"""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
