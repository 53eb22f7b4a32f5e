"""Shared test setup: headless plotting, and the longest test files first.

pytest-xdist's ``--dist loadfile`` hands the test files to its workers in
collection order, one file at a time (with ``--no-loadscope-reorder``, in
pyproject.toml's addopts: by default pytest-xdist sorts the files by their
number of tests, most first, which puts the one-test walks last).  A long file collected late then
runs alone at the end while the other worker idles; starting the longest
files first (longest first: the rest are short) keeps both workers busy
until the end.
"""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

#: Test files run first, longest first (wall time of one worker on a
#: 2-core machine, about: 240, 220, 180, 150, 150, 90, 80, 80, 65, 50, 45,
#: 40 and 40 s), so that no long file is left to run alone at the end.
LONGEST_FILES = ("test_walk_sea.py", "test_walk_gravel.py", "test_walk.py",
                 "test_walk_plans.py", "test_stand_sea.py",
                 "test_leg_experiments.py", "test_sweep.py",
                 "test_walk_plate_pit.py", "test_sea.py", "test_toe_off.py",
                 "test_sysid.py", "test_stand.py", "test_cinder_blocks.py")


def pytest_collection_modifyitems(items):
    def rank(item):
        name = item.path.name
        return (LONGEST_FILES.index(name) if name in LONGEST_FILES
                else len(LONGEST_FILES))

    items.sort(key=rank)   # stable: the order within each group stays
