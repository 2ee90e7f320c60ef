"""Build hook: the wheel carries the shipped weights inside the package.

The weights live at the top of the repository (``weights/``, as the design card lays
out); ``build_py`` copies them to ``stadnet_keras/_weights/`` in the build tree, so a
wheel (and an install from the sdist, which carries ``weights/`` through MANIFEST.in)
has them where :func:`stadnet_keras.depth.estimators.default_weights_directory` looks.
Everything else is declared in setup.cfg.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

WEIGHT_SUFFIXES = (".keras", ".json", ".md")


class BuildWithWeights(build_py):
    def run(self):
        super().run()
        source = Path(__file__).resolve().parent / "weights"
        target = Path(self.build_lib) / "stadnet_keras" / "_weights"
        for path in sorted(source.rglob("*")):
            if path.is_file() and path.suffix in WEIGHT_SUFFIXES:
                destination = target / path.relative_to(source)
                destination.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, destination)


setup(cmdclass={"build_py": BuildWithWeights})
