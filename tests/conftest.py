"""Test set-up: tests import shared stand-ins from this folder."""

import sys
from pathlib import Path
from types import SimpleNamespace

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


TICK = 0.002   # seconds the fake clock advances per reading


@pytest.fixture
def ticking_clock(monkeypatch):
    """The mask problem's clock, advanced by `TICK` per reading: budgets end after a fixed amount
    of work, whatever the machine's load, so budget tests assert no wall-clock times."""
    now = [0.0]

    def perf_counter() -> float:
        now[0] += TICK
        return now[0]

    monkeypatch.setattr("diffproxy.maskfit.problem.time", SimpleNamespace(perf_counter=perf_counter))
