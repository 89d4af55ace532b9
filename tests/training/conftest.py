"""Training tests run eagerly (the ``eager_training`` fixture of tests/conftest.py) unless marked
``compiled``."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _eager_unless_marked_compiled(request):
    if "compiled" not in request.keywords:
        request.getfixturevalue("eager_training")
