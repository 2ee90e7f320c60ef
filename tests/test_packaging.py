"""What a user's ``pip install`` gets: a complete wheel, one OpenCV, the locked versions.

The wheel test builds the package from this checkout without build isolation (the
locked setuptools and wheel are already installed, and tests use no network), checks its
file list, installs it without ``-e`` and without dependencies into a throw-away venv
that sees the locked packages of the running environment through a ``.pth`` line, and
loads the shipped depth estimators from that install.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
WEIGHT_FILES = ("depth_estimators.json", "neck.keras", "left_hand.keras", "right_hand.keras")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    environment = {**os.environ, "PIP_NO_INDEX": "1"}
    subprocess.run(
        [sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(ROOT)],
        check=True, capture_output=True, env=environment, timeout=300,
    )
    wheels, sdists = sorted(out.glob("*.whl")), sorted(out.glob("*.tar.gz"))
    assert len(wheels) == 1 and len(sdists) == 1, sorted(out.iterdir())
    return wheels[0], sdists[0]


@pytest.mark.slow
def test_wheel_and_sdist_carry_the_depth_estimators(built):
    import tarfile

    wheel, sdist = built
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in WEIGHT_FILES:
        assert f"stadnet_keras/_weights/depth/{name}" in names, name
    for name in ("chalearn.yaml", "praxis.yaml", "demo.yaml"):
        assert f"stadnet_keras/configs/{name}" in names
    assert not [name for name in names if name.startswith(("tests/", "benchmarks/", "weights/"))]
    with tarfile.open(sdist) as archive:
        members = {Path(*Path(member).parts[1:]).as_posix() for member in archive.getnames()}
    for name in WEIGHT_FILES:
        assert f"weights/depth/{name}" in members, name
    assert "requirements.lock" in members and "setup.py" in members


@pytest.mark.slow
def test_wheel_installed_without_editable_loads_the_shipped_estimators(built, tmp_path):
    wheel, _ = built
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    target = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                 check=True, capture_output=True, text=True).stdout.strip())
    # the locked dependencies of this environment, but not its editable stadnet_keras
    # (a plain path line runs none of the .pth files in that folder)
    (target / "locked_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target", str(target), str(wheel)],
        check=True, capture_output=True, timeout=300,
    )
    probe = (
        "import numpy as np, stadnet_keras\n"
        "from stadnet_keras.depth.estimators import default_weights_directory, load_depth_estimators\n"
        "print(stadnet_keras.__file__)\n"
        "print(default_weights_directory())\n"
        "print(load_depth_estimators().__class__.__name__)\n"
    )
    # nothing may point the probe back at this checkout
    environment = {key: value for key, value in os.environ.items() if key not in ("STADNET_WEIGHTS", "PYTHONPATH")}
    result = subprocess.run([str(python), "-c", probe], cwd=tmp_path, capture_output=True, text=True,
                            env=environment, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    package_file, weights_directory, loaded = result.stdout.split()[-3:]
    assert Path(package_file).is_relative_to(target), package_file
    assert Path(weights_directory) == target / "stadnet_keras" / "_weights" / "depth"
    assert loaded == "DepthEstimators"


def test_exactly_one_distribution_provides_cv2():
    """mediapipe depends on opencv-contrib-python; so do we, so nothing else writes cv2/."""
    providers = importlib.metadata.packages_distributions().get("cv2", [])
    assert sorted(set(providers)) == ["opencv-contrib-python"], providers
    import cv2

    assert cv2.__version__ == importlib.metadata.version("opencv-contrib-python").rsplit(".", 1)[0]


def _locked():
    pins = {}
    for line in LOCK.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"{LOCK.name}: every line must pin one version. Received: {line!r}"
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_environment_matches_the_lock():
    """``make install`` installs with the lock as constraints: what runs is what was locked."""
    if os.environ.get("STADNET_UNLOCKED"):
        pytest.skip("make test-latest runs the suite on purpose without the lock")
    pins = _locked()
    for name in ("tensorflow", "keras", "numpy", "mediapipe", "opencv-contrib-python", "scikit-learn", "h5py"):
        assert importlib.metadata.version(name) == pins[name], name
    assert not pins["keras"].startswith("3.16"), "keras 3.16 with numpy 1.x breaks model.save"
