"""stadnet_keras.exports: lazy public names, and imports that wait for another library (import_with)."""

import subprocess
import sys


def run(code: str) -> list[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120).stdout.split()


def test_lazy_names_are_imported_on_first_use():
    code = ("import sys\n"
            "from stadnet_keras.exports import lazy_exports\n"
            "getattr_, dir_, names = lazy_exports('colorsys_user', {'rgb_to_hsv': 'colorsys'})\n"
            "print('colorsys' in sys.modules, names, getattr_('rgb_to_hsv').__name__, 'colorsys' in sys.modules)")
    assert run(code) == ["False", "['rgb_to_hsv']", "rgb_to_hsv", "True"]


def test_import_with_waits_for_the_library_then_leaves_sys_meta_path():
    code = ("import sys\n"
            "from stadnet_keras.exports import import_with\n"
            "import_with('fractions', ['colorsys'])\n"
            "import_with('fractions', ['colorsys'])  # once only\n"
            "print('colorsys' in sys.modules, sum(getattr(f, 'library', None) == 'fractions' for f in sys.meta_path))\n"
            "import fractions\n"
            "print('colorsys' in sys.modules, sum(getattr(f, 'library', None) == 'fractions' for f in sys.meta_path))\n"
            "print(type(fractions.__loader__).__name__, type(fractions.__spec__.loader).__name__, fractions.Fraction(1, 2))")
    assert run(code) == ["False", "1", "True", "0", "SourceFileLoader", "SourceFileLoader", "1/2"]


def test_import_with_imports_at_once_when_the_library_is_there():
    code = ("import sys, fractions\n"
            "from stadnet_keras.exports import import_with\n"
            "import_with('fractions', ['colorsys'])\n"
            "print('colorsys' in sys.modules, any(getattr(f, 'library', None) == 'fractions' for f in sys.meta_path))")
    assert run(code) == ["True", "False"]


def test_a_module_that_fails_is_a_warning_not_a_broken_import():
    code = ("import logging, sys\n"
            "logging.basicConfig(stream=sys.stdout, format='%(levelname)s %(message)s')\n"
            "from stadnet_keras.exports import import_with\n"
            "import_with('fractions', ['no_such_module_here'])\n"
            "import fractions\n"
            "print(fractions.Fraction(3, 4))")
    output = run(code)
    assert output[0] == "WARNING" and "no_such_module_here" in " ".join(output) and output[-1] == "3/4"
