"""The one registry idiom (stadnet_keras.registry) and the four registries built on it."""

import subprocess
import sys
from typing import Protocol

import pytest

from stadnet_keras.registry import Registry, protocol_members


class Shape(Protocol):
    sides: int

    def area(self) -> float: ...


def test_register_get_and_order():
    shapes = Registry("shape", Shape)

    @shapes.register("square", help="four equal sides")
    class Square:
        sides = 4

        def area(self):
            return 1.0

    shapes.register("triangle", type("Triangle", (), {"sides": 3, "area": lambda self: 0.5}), help="three sides")
    assert list(shapes) == ["square", "triangle"] and shapes.names() == ("square", "triangle") and len(shapes) == 2
    assert shapes.get("square") is Square and shapes.get("square")().area() == 1.0
    assert "square" in shapes and "circle" not in shapes
    assert [(name, entry.help) for name, entry in shapes.items()] == [("square", "four equal sides"), ("triangle", "three sides")]
    with pytest.raises(ValueError, match=r"^Unknown shape; expected one of square, triangle\. Received: 'circle'$"):
        shapes.get("circle")
    with pytest.raises(ValueError, match="already registered.*Received"):
        shapes.register("square", Square)
    shapes.unregister("square")  # a plug-in (or a test) that registered an entry for a while
    assert shapes.names() == ("triangle",)
    with pytest.raises(ValueError, match="Received: 'square'"):
        shapes.get("square")
    shapes.register("square", Square)  # and may register it again
    assert shapes.get("square") is Square


def test_entries_missing_a_protocol_member_are_refused_when_resolved():
    shapes = Registry("shape", Shape)
    shapes.register("line", type("Line", (), {"area": lambda self: 0.0}))  # no `sides`
    with pytest.raises(TypeError, match="shape 'line' does not follow Shape: it lacks sides. Received"):
        shapes.get("line")
    assert protocol_members(Shape) == ("area", "sides")


def test_lazy_entries_are_imported_on_first_use_only():
    probe = (
        "import sys\n"
        "from stadnet_keras.registry import Registry\n"
        "things = Registry('thing')\n"
        "things.register('fractions', 'fractions:Fraction', help='a rational number')\n"
        "things.register('module', 'colorsys')\n"
        "before = 'fractions' in sys.modules or 'colorsys' in sys.modules\n"
        "print(before, things.help('fractions'), things.target('module'), things.get('fractions')(1, 2),"
        " things.get('module').__name__)\n"
    )
    output = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert output.split() == ["False", "a", "rational", "number", "colorsys", "1/2", "colorsys"]


def test_the_package_registries_follow_their_protocols():
    from stadnet_keras.cli import COMMANDS
    from stadnet_keras.inference.export_formats import FORMATS
    from stadnet_keras.pose.backends import BACKENDS
    from stadnet_keras.pose.formats import FORMAT_CHOICES, POSE_FORMATS

    assert list(BACKENDS) == ["mediapipe"]
    assert FORMAT_CHOICES == ("auto", "openpose", "mmpose", "mediapipe-json", "pose-format")
    assert list(FORMATS) == ["savedmodel", "tflite", "onnx", "preset"]
    for registry in (BACKENDS, POSE_FORMATS, FORMATS, COMMANDS):
        for name in registry:
            registry.get(name)  # imports it and checks every member of the registry's protocol
            assert registry.help(name), (registry, name)
