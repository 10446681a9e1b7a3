"""ParamSpace: sampling, normalisation, validation and fingerprints."""

import numpy as np
import pytest

from diffproxy.errors import ParamError
from diffproxy.params import ParamSpace, ParamSpec


def space() -> ParamSpace:
    return ParamSpace((
        ParamSpec("count", "int", 1, 64, 8, mean=8, std=3, artist_low=2, artist_high=16),
        ParamSpec("gap", "float", 0.0, 1.0, 0.1, mean=0.05, std=0.05, artist_low=0.0, artist_high=0.2),
        ParamSpec("flip", "bool", 0, 1, False, mean=0.25),
        ParamSpec("mode", "choice", 0, 0, "max", choices=("add", "max")),
    ))


def test_defaults_and_validate_fill_missing():
    s = space()
    assert s.defaults() == {"count": 8, "gap": 0.1, "flip": False, "mode": 1}
    assert s.validate({"count": 3})["count"] == 3
    assert s.validate({"mode": "add"})["mode"] == 0


@pytest.mark.parametrize("bad, needle", [
    ({"nope": 1}, "unknown parameter 'nope'"),
    ({"count": 2.5}, "parameter 'count'"),
    ({"count": 65}, "outside its range"),
    ({"gap": "x"}, "parameter 'gap'"),
    ({"gap": float("nan")}, "not finite"),
    ({"flip": 3}, "parameter 'flip'"),
    ({"mode": "min"}, "not one of"),
])
def test_validate_names_the_culprit(bad, needle):
    with pytest.raises(ParamError, match=needle):
        space().validate(bad)


def test_artist_samples_stay_in_artist_range_and_are_seeded():
    s = space()
    a = s.sample(500, seed=3)
    assert a == s.sample(500, seed=3)
    assert a != s.sample(500, seed=4)
    counts = np.array([p["count"] for p in a])
    gaps = np.array([p["gap"] for p in a])
    assert counts.min() >= 2 and counts.max() <= 16
    assert 0.0 <= gaps.min() and gaps.max() <= 0.2
    assert abs(np.median(counts) - 8) <= 1          # centred on the artist mean
    assert abs(np.mean([p["flip"] for p in a]) - 0.25) < 0.07
    assert all(isinstance(p["count"], int) for p in a)


def test_uniform_prior_covers_integer_ends_fairly():
    counts = np.array([p["count"] for p in space().sample(3000, seed=0, prior="uniform")])
    hist = np.bincount(counts, minlength=17)[2:17]
    assert hist.min() > 0.6 * hist.mean()


def test_normalize_denormalize_round_trip():
    s = space()
    p = {"count": 9, "gap": 0.15, "flip": True, "mode": 1}
    z = s.normalize(p)
    assert z.shape == (4,) and np.all((z >= 0) & (z <= 1))
    assert np.isclose(z[0], (9 - 2) / 14) and np.isclose(z[1], 0.75)
    assert s.denormalize(z) == p
    batch = s.normalize([p, s.defaults()])
    assert batch.shape == (2, 4)
    assert s.denormalize(np.array([0.52, 0.5, 0.2, 0.0]))["count"] == round(2 + 0.52 * 14)


def test_normalize_clips_unless_told_not_to():
    s = space()
    assert s.normalize({"gap": 0.6})[1] == 1.0
    assert s.normalize({"gap": 0.6}, clip=False)[1] == pytest.approx(3.0)


def test_clamp_converts_and_bounds():
    s = space()
    c = s.clamp({"count": 100.4, "gap": -1})
    assert c["count"] == 64 and c["gap"] == 0.0


def test_fingerprint_is_stable_and_sensitive():
    assert space().fingerprint() == space().fingerprint()
    other = ParamSpace(tuple(space().specs[:3]) + (ParamSpec("mode", "choice", 0, 0, 0, choices=("add", "min")),))
    assert other.fingerprint() != space().fingerprint()
    moved = ParamSpace((ParamSpec("count", "int", 1, 64, 8, artist_low=2, artist_high=20),) + space().specs[1:])
    assert moved.fingerprint() != space().fingerprint()


def test_json_round_trip_keeps_fingerprint():
    s = space()
    assert ParamSpace.from_json(s.to_json()).fingerprint() == s.fingerprint()


def test_bad_declarations_fail():
    with pytest.raises(ParamError):
        ParamSpec("x", "float", 0, 1, 2.0)
    with pytest.raises(ParamError):
        ParamSpec("x", "float", 0, 1, 0.5, artist_low=-1)
    with pytest.raises(ParamError):
        ParamSpace((ParamSpec("x", "float", 0, 1, 0.5), ParamSpec("x", "float", 0, 1, 0.5)))


def test_integer_grid_lists_every_artist_value_normalised_and_clips_a_window():
    s = ParamSpec("n", "int", 1, 64, 8, artist_low=4, artist_high=12)
    np.testing.assert_allclose(s.integer_grid(), (np.arange(4, 13) - 4) / 8)
    np.testing.assert_allclose(s.integer_grid(10, 20), [0.75, 0.875, 1.0])   # clipped to the artist range
