"""A non-editable install (``pip install .``) works away from the source
tree: the THOR model ships inside the package."""

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

_IGNORE = shutil.ignore_patterns(".git", "build", "dist", "*.egg-info",
                                 "__pycache__", ".pytest_cache", "out")


def _copy_source(dst: Path) -> None:
    """Copies the source tree, leaving out build products and any virtual
    environment kept in it."""
    def ignore(folder, names):
        skipped = set(_IGNORE(folder, names))
        return skipped | {n for n in names
                          if (Path(folder) / n / "pyvenv.cfg").exists()}

    shutil.copytree(REPO, dst, ignore=ignore)


def _can_build_wheels_offline() -> bool:
    return (importlib.util.find_spec("wheel") is not None
            or importlib.util.find_spec("setuptools.command.bdist_wheel")
            is not None)


@pytest.mark.slow
@pytest.mark.skipif(not _can_build_wheels_offline(),
                    reason="building a wheel without downloads needs the "
                    "wheel package (pip install -e '.[test]') or "
                    "setuptools >= 70.1")
def test_installed_package_runs_outside_the_source_tree(tmp_path):
    src = tmp_path / "src"
    _copy_source(src)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages",
                    "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    # The source tree must not leak in through PYTHONPATH.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    install = subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps",
         "--no-build-isolation", "--no-index", "--ignore-installed",
         str(src)], capture_output=True, text=True, env=env)
    assert install.returncode == 0, install.stdout + install.stderr

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = subprocess.run(
        [str(python), "-c", "import thor_drake, thor_drake.model as m; "
         "print(thor_drake.__file__); print(m.MODEL_DIR)"],
        capture_output=True, text=True, env=env, cwd=elsewhere, check=True)
    package_file, model_dir = map(Path, where.stdout.split())
    # The venv's copy wins over an editable install in the base
    # interpreter's site-packages, and it carries its own model.
    assert package_file.is_relative_to(venv), package_file
    assert model_dir.is_relative_to(venv), model_dir
    assert (model_dir / "thor.urdf").is_file()

    run = subprocess.run(
        [str(venv / "bin" / "thor-drake"), "run",
         str(REPO / "diagrams" / "stand.yaml"), "--duration", "0.05",
         "--set", "metrics.settle_time_s=0",
         "--metrics", "out.json"],
        capture_output=True, text=True, env=env, cwd=elsewhere)
    assert run.returncode == 0, run.stderr
    metrics = json.loads((elsewhere / "out.json").read_text())
    assert metrics["sim_time_s"] == pytest.approx(0.05)
    assert metrics["fell"] is False
