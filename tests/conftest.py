"""Module-scoped scenes: each test module traces them once; its tests only read them."""

import pytest

from _scenes import buckling_scene, default_scene


@pytest.fixture(scope="module")
def default_diagram():
    return default_scene()


@pytest.fixture(scope="module")
def buckling_diagram():
    return buckling_scene()
