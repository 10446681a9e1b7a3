"""The seven shipped proxies load, match their generator's parameter space, and still produce the
images they produced when they were exported (a stored fingerprint of a few outputs per model).

After retraining or re-exporting a model, refresh the stored values with
`python tests/test_shipped_models.py` and commit tests/data/shipped_models.json with the model.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from diffproxy import generators, proxy

STORED = Path(__file__).resolve().parent / "data" / "shipped_models.json"
SHIPPED = ("arc_pavement", "brick", "pptbf", "scratches", "stripes", "tile_brick", "tile_paraboloid")
PIXELS = (3, 17, 33, 50)      # rows and columns of the probed pixels (the shipped proxies are 64²)
SAMPLES = 3


def probe(name: str) -> dict:
    """What is stored per model: the space fingerprint, and per artist-prior sample the image mean
    and a 4×4 grid of pixels."""
    net = proxy.load(name)
    theta = torch.tensor(net.space.normalize(net.space.sample(SAMPLES, seed=0)), dtype=torch.float32)
    with torch.no_grad():
        images = net(theta)[:, 0]
    rows = torch.tensor(PIXELS)
    grid = images[:, rows][:, :, rows]
    return {"fingerprint": net.space.fingerprint(), "res": net.res,
            "means": images.mean(dim=(1, 2)).tolist(), "pixels": grid.reshape(SAMPLES, -1).tolist()}


def stored() -> dict:
    return json.loads(STORED.read_text())


def test_every_generator_ships_a_model():
    assert set(SHIPPED) <= set(generators.names())
    assert set(stored()) == set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_matches_its_generator_and_its_stored_outputs(name):
    want, got = stored()[name], probe(name)
    assert got["fingerprint"] == generators.get(name).space.fingerprint() == want["fingerprint"]
    assert got["res"] == want["res"]
    torch.testing.assert_close(torch.tensor(got["means"]), torch.tensor(want["means"]), atol=1e-4, rtol=0)
    torch.testing.assert_close(torch.tensor(got["pixels"]), torch.tensor(want["pixels"]), atol=1e-4, rtol=0)


if __name__ == "__main__":
    STORED.write_text(json.dumps({n: probe(n) for n in SHIPPED}, indent=1) + "\n")
    print(f"wrote {STORED}")
