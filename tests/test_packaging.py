"""What a user's ``pip install`` gets: a complete wheel, one OpenCV, the locked versions.

The wheel test builds the package from this checkout without build isolation (the
locked setuptools and wheel are already installed, and tests use no network), checks its
file list, installs it without ``-e`` and without dependencies into a throw-away venv
that sees the locked packages of the running environment through a ``.pth`` line, and
loads the shipped depth estimators, every kind of saved model (after only ``import keras,
stadnet_keras``) and a preset from that install.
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


@pytest.fixture(scope="module")
def installed(built, tmp_path_factory):
    """``(python, site-packages)`` of a throw-away venv holding the wheel (not editable) and seeing the locked
    dependencies of this environment."""
    wheel, _ = built
    venv = tmp_path_factory.mktemp("wheel_venv") / "venv"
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
    return python, target


def run_installed(installed, probe: str, cwd):
    """Run ``probe`` with the installed wheel; nothing may point it back at this checkout."""
    environment = {key: value for key, value in os.environ.items() if key not in ("STADNET_WEIGHTS", "PYTHONPATH")}
    result = subprocess.run([str(installed[0]), "-c", probe], cwd=cwd, capture_output=True, text=True,
                            env=environment, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout.split()


@pytest.mark.slow
def test_wheel_installed_without_editable_loads_the_shipped_estimators(installed, tmp_path):
    probe = (
        "import numpy as np, stadnet_keras\n"
        "from stadnet_keras.depth.estimators import default_weights_directory, load_depth_estimators\n"
        "print(stadnet_keras.__file__)\n"
        "print(default_weights_directory())\n"
        "print(load_depth_estimators().__class__.__name__)\n"
    )
    package_file, weights_directory, loaded = run_installed(installed, probe, tmp_path)[-3:]
    target = installed[1]
    assert Path(package_file).is_relative_to(target), package_file
    assert Path(weights_directory) == target / "stadnet_keras" / "_weights" / "depth"
    assert loaded == "DepthEstimators"


@pytest.mark.slow
def test_the_installed_wheel_loads_every_saved_kind_and_a_preset_after_one_import(installed, tmp_path):
    """`import keras, stadnet_keras` then `keras.saving.load_model` for each kind of file, and
    `StaDNetHead.from_preset` on a preset exported from a tiny run predicts what the run predicts."""
    import numpy as np

    from stadnet_keras.inference import load_run
    from stadnet_keras.inference.export import export_run, sample_inputs
    from stadnet_keras.inference.export_formats import input_specs
    from stadnet_keras.models.stadnet import StaDNet
    from tests.run_helpers import make_tiny_run

    made = make_tiny_run(tmp_path)
    artifacts = load_run(made["run"])
    export_run(made["run"], tmp_path / "exports", format="preset", artifacts=artifacts, verify=False)
    StaDNet.from_head(artifacts.head, artifacts.static_detector).save(tmp_path / "full.keras")
    inputs = sample_inputs(input_specs(artifacts.head, 2))
    np.savez(tmp_path / "inputs.npz", expected=artifacts.head.predict_on_batch(inputs), **inputs)
    files = [made["run"] / "head.keras", made["run"] / "static_detector.keras", tmp_path / "full.keras",
             made["depth_dir"] / "neck.keras"]
    probe = (
        "import keras, stadnet_keras, numpy as np\n"
        f"for path in {[str(path) for path in files]!r}:\n"
        "    print(type(keras.saving.load_model(path, safe_mode=True)).__name__)\n"
        "from stadnet_keras import StaDNetHead\n"
        f"head = StaDNetHead.from_preset({str(tmp_path / 'exports' / 'head.preset')!r})\n"
        f"arrays = dict(np.load({str(tmp_path / 'inputs.npz')!r}))\n"
        "expected = arrays.pop('expected')\n"
        "print(stadnet_keras.__file__, float(np.abs(head.predict_on_batch(arrays) - expected).max()))\n"
    )
    *kinds, package_file, difference = run_installed(installed, probe, tmp_path)[-6:]
    assert kinds == ["StaDNetHead", "StaticDetector", "StaDNet", "Functional"]
    assert Path(package_file).is_relative_to(installed[1]) and float(difference) <= 1e-6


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
