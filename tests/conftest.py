"""Shared test setup: headless plotting, and the longest test files first.

pytest-xdist's ``--dist loadfile`` hands the test files to its workers in
collection order, one file at a time.  A long file collected late (the
SEA walk, about 4 minutes) then runs alone at the end while the other
worker idles; starting the longest files first keeps both workers busy
until the end.
"""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

#: Test files run first, longest first (wall time of one worker on a
#: 2-core machine: about 240, 220 and 200 s).
LONGEST_FILES = ("test_walk_sea.py", "test_walk_gravel.py", "test_walk.py")


def pytest_collection_modifyitems(items):
    def rank(item):
        name = item.path.name
        return (LONGEST_FILES.index(name) if name in LONGEST_FILES
                else len(LONGEST_FILES))

    items.sort(key=rank)   # stable: the order within each group stays
