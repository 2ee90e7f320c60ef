"""The fault-injection suite: every test under ``tests/faults/`` is marked ``faults``.

Run it alone with ``.venv/bin/python -m pytest -m faults`` (or ``pytest tests/faults``);
``make test`` runs it with the rest of the suite.
"""

import pytest


def pytest_collection_modifyitems(config, items):
    for item in items:
        if "/tests/faults/" in str(item.path).replace("\\", "/"):
            item.add_marker(pytest.mark.faults)
