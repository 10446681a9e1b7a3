"""Test set-up: tests import shared stand-ins from this folder."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="module")
def standin_generators():
    """The stand-in generators registered for one test module and removed after it."""
    from diffproxy import generators
    from mask_standins import MASK_STRIPES
    from proxy_standins import STRIPES

    with generators.registered(MASK_STRIPES), generators.registered(STRIPES):
        yield


@pytest.fixture(scope="session")
def backbone():
    """The perceptual backbone the optimiser tests share (the offline fallback here): built once."""
    from diffproxy.perceptual import load_backbone

    return load_backbone("auto")
