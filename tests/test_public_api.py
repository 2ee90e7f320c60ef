"""The public API: every exported name resolves, and importing the package is light."""

import subprocess
import sys

import stadnet_keras


def test_every_public_name_resolves():
    for name in stadnet_keras.__all__:
        assert getattr(stadnet_keras, name) is not None, name


def test_import_does_not_start_tensorflow():
    code = "import sys, stadnet_keras; from stadnet_keras import PoseSequence, filter_pose; print('tensorflow' in sys.modules)"
    output = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert output.strip() == "False"


def test_every_keras_class_of_the_package_is_in_a_registering_module():
    """Each `register_keras_serializable` decorator lives in a module `import stadnet_keras` registers."""
    import ast
    from pathlib import Path

    package = Path(stadnet_keras.__file__).parent
    found = set()
    for path in package.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        decorators = [node for item in ast.walk(tree) if isinstance(item, ast.ClassDef) for node in item.decorator_list]
        if any("register_keras_serializable" in ast.unparse(node) for node in decorators):
            found.add(".".join(path.relative_to(package.parent).with_suffix("").parts))
    assert found == {"stadnet_keras.models.stadnet", "stadnet_keras.models.static_detector",
                     "stadnet_keras.training.compiling"}
    covered = {module for module in found if any(module == name or module.startswith(name + ".")
                                                  for name in stadnet_keras.SERIALIZABLE_MODULES)}
    assert covered == found


SAVE_EVERY_KIND = """
import keras
from stadnet_keras.models import StaDNet, StaDNetHead, build_static_detector
from stadnet_keras.training.compiling import FusedAdam, compile_for_fit
from tests.run_helpers import tiny_depth_estimators
head = StaDNetHead(num_classes=3, sequence_length=4, embedding_dim=8, pose_units=4, fusion_units=8, rnn_units=4,
                   dynamic_units=4)
detector = build_static_detector(crop_size=75, weights=None, embedding_dim=8)
head.save("{folder}/head.keras")
detector.save("{folder}/static_detector.keras")
StaDNet.from_head(head, detector).save("{folder}/full.keras")
tiny_depth_estimators().save("{folder}/depth")
compile_for_fit(head, FusedAdam(1e-3), "sparse_categorical_crossentropy", ["accuracy"])
head.save("{folder}/last.keras")
"""

LOAD_EVERY_KIND = """
import sys
{imports}
print("keras" in sys.modules)
for name in ("head", "static_detector", "full", "depth/neck"):
    print(type(keras.saving.load_model("{folder}/" + name + ".keras", safe_mode=True)).__name__)
print(type(keras.saving.load_model("{folder}/last.keras", compile=True).optimizer).__name__)
"""


def test_import_stadnet_keras_is_all_load_model_needs(tmp_path):
    """In fresh processes, with Keras imported before or after the package, every kind of file loads."""
    import os
    from pathlib import Path

    root = Path(stadnet_keras.__file__).resolve().parents[1]
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-c", SAVE_EVERY_KIND.format(folder=tmp_path)], cwd=root, env=environment,
                   check=True, capture_output=True, timeout=600)
    for imports in ("import keras, stadnet_keras", "import stadnet_keras, keras"):
        result = subprocess.run([sys.executable, "-c", LOAD_EVERY_KIND.format(folder=tmp_path, imports=imports)],
                                cwd=tmp_path, env=environment, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, result.stderr[-2000:]
        assert result.stdout.split() == ["True", "StaDNetHead", "StaticDetector", "StaDNet", "Functional", "FusedAdam"]


def test_the_package_alone_does_not_import_keras_and_waits_for_it():
    code = ("import sys, stadnet_keras\n"
            "print('keras' in sys.modules, 'stadnet_keras.models' in sys.modules)\n"
            "import keras\n"
            "print('stadnet_keras.models' in sys.modules, keras.saving.get_registered_object('stadnet_keras>StaDNetHead'))")
    output = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300).stdout
    assert output.split()[:3] == ["False", "False", "True"]
    assert "StaDNetHead" in output.split()[-1]
