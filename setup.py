"""Build hook: ships the THOR model (models/thor) inside the package.

The model stays at ``models/thor`` in the source tree, where
``make_thor_urdf.py`` writes it and users read it.  A wheel (``pip install
.``) also carries a copy at ``thor_drake/models/thor``, which
:mod:`thor_drake.model` prefers when present.  Editable installs use the
source tree's copy.  Everything else is in pyproject.toml.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

MODEL_SOURCE = Path(__file__).resolve().parent / "models" / "thor"
MODEL_IN_PACKAGE = Path("thor_drake") / "models" / "thor"


class BuildPyWithModel(build_py):
    """build_py that also copies models/thor into the built package."""

    def run(self):
        super().run()
        if self.editable_mode:
            return
        if not (MODEL_SOURCE / "thor.urdf").is_file():
            raise FileNotFoundError(
                f"{MODEL_SOURCE / 'thor.urdf'} is missing: run "
                "models/thor/make_thor_urdf.py")
        shutil.copytree(MODEL_SOURCE, Path(self.build_lib) / MODEL_IN_PACKAGE,
                        dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithModel})
