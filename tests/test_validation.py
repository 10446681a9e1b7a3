"""Seeds, time budgets and devices: one check each, shared by every command."""

import math

import numpy as np
import pytest

from diffproxy import generators
from diffproxy.data import write_dataset
from diffproxy.errors import ParamError
from diffproxy.validation import SEED_LIMIT, check_device, check_seed, check_time_budget


@pytest.mark.parametrize("seed", [0, 1, SEED_LIMIT - 1, np.int64(7)])
def test_seeds_in_range_pass(seed):
    assert check_seed(seed) == int(seed)


@pytest.mark.parametrize("seed", [-1, SEED_LIMIT, 2**64, 2**64 + 1, 1.0, True, "3"])
def test_seeds_out_of_range_or_not_integers_are_refused(seed):
    with pytest.raises(ParamError, match="render seed"):
        check_seed(seed, "render seed")


def test_generators_and_datasets_refuse_wrapping_seeds(tmp_path):
    gen = generators.get("stripes")
    for seed in (-1, 2**64):
        with pytest.raises(ParamError, match=r"\[0, 2\^63\)"):
            gen.render(None, 16, seed=seed)
        with pytest.raises(ParamError, match="sampling seed"):
            write_dataset(tmp_path, "stripes", 1, res=16, sample_seed=seed, progress=False)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("budget", [-5, 0, math.nan, math.inf, -math.inf, "10", None])
def test_time_budgets_must_be_positive_finite_numbers(budget):
    with pytest.raises(ParamError, match="time budget"):
        check_time_budget(budget)
    assert check_time_budget(0.5) == 0.5


@pytest.mark.parametrize("name, message", [("abacus", "unknown device"), ("cuda:0", "CUDA is not available"),
                                           ("meta", "not supported")])
def test_unusable_devices_are_refused(name, message):
    import torch

    if torch.cuda.is_available() and name.startswith("cuda"):
        pytest.skip("CUDA is present here")
    with pytest.raises(ParamError, match=message):
        check_device(name)
    assert check_device("cpu").type == "cpu"
