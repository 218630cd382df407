"""A non-editable install carries its models: pip install . into a fresh
virtual environment, then drake-vio simulate from another folder.

The fresh venv sees the packages of the environment running the tests
(drake, numpy, setuptools, pip, …: nothing is downloaded) through a .pth
file, not through ``--system-site-packages``: from inside a venv, that
flag gives the *base* interpreter's packages, which may lack them or carry
an old setuptools that cannot build the project."""

import os
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# The installed copy must be the one that runs: no PYTHONPATH into a
# checkout.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}


@pytest.mark.slow
def test_a_plain_install_finds_its_models(tmp_path):
    venv = tmp_path / "venv"
    # The venv sees this environment's packages (module docstring); the
    # project itself is installed into it, not editable.
    subprocess.run([sys.executable, "-m", "venv", "--without-pip",
                    str(venv)], check=True, timeout=300)
    python = venv / "bin" / "python"
    own = subprocess.run([str(python), "-c", "import sysconfig; print("
                          "sysconfig.get_paths()['purelib'])"], check=True,
                         capture_output=True, text=True,
                         env=ENV).stdout.strip()
    ours = dict.fromkeys([sysconfig.get_paths()["purelib"],
                          sysconfig.get_paths()["platlib"],
                          *site.getsitepackages()])
    # site.addsitedir, not bare paths: the .pth files in those folders
    # must run too (Pinocchio's wheel puts its package under
    # cmeel.prefix/, reached through its own cmeel.pth).
    (Path(own) / "tests_environment.pth").write_text(
        "".join(f"import site; site.addsitedir({path!r})\n"
                for path in ours), encoding="utf-8")
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", str(REPO)], check=True,
                   timeout=600, capture_output=True, env=ENV)
    where = subprocess.run(
        [str(python), "-c", "import drake_vio.arm as a; print(a.__file__); "
         "print(a.MODELS_DIR)"], check=True, capture_output=True, text=True,
        cwd=tmp_path, timeout=120, env=ENV).stdout.split()
    assert all(str(venv) in w for w in where), where
    run = tmp_path / "elsewhere"
    run.mkdir()
    result = subprocess.run(
        [str(venv / "bin" / "drake-vio"), "simulate", "--no-replay", "--out",
         "X", "--scenario-text", "{duration: 0.3}"], cwd=run,
        capture_output=True, text=True, timeout=600, env=ENV)
    assert result.returncode == 0, result.stderr
    assert (run / "X" / "metrics.json").is_file()
    result = subprocess.run(
        [str(venv / "bin" / "drake-vio"), "simulate", "--no-replay", "--out",
         "Y", "--scenario-name", "realistic", "--scenario-text",
         "{duration: 0.2}"], cwd=run, capture_output=True, text=True,
        timeout=600, env=ENV)
    assert result.returncode == 0, result.stderr
    # The shipped experiments are package data, found by name.
    found = subprocess.run(
        [str(python), "-c", "from drake_vio.compare import experiment_file, "
         "load_experiment; print(experiment_file('calibration')); "
         "print(len(load_experiment('estimators').cells()))"], cwd=run,
        capture_output=True, text=True, timeout=300, env=ENV)
    assert found.returncode == 0, found.stderr
    path, cells = found.stdout.split()
    assert str(venv) in path and path.endswith("calibration.yaml")
    assert int(cells) > 0
