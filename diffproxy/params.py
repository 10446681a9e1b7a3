"""Declarative parameter spaces for generators and filters.

Every generator and filter describes its parameters as a `ParamSpace`. Optimisers and proxies work
in *normalised* space: [0, 1] over each parameter's artist range (the range a proxy is trained on).
Integers are continuous there and rounded on the way back to raw units. The `fingerprint` of a space
is stored in every dataset and checkpoint so a proxy can never be paired with a changed generator.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from scipy.special import ndtr, ndtri

from .errors import ParamError

KINDS = ("float", "int", "bool", "choice")
PRIORS = ("artist", "uniform")

Value = float | int | bool
Params = dict[str, Value]


@dataclass(frozen=True)
class ParamSpec:
    """One scalar parameter: its kind, full range, default and artist prior.

    `low`/`high` is the full (node) range that `validate` enforces. `artist_low`/`artist_high` is the
    sub-range artists use; it is the proxy range and the unit interval of normalised space. The
    artist prior is a normal(`mean`, `std`) truncated to that sub-range (for bool, `mean` is the
    probability of True). For `choice`, values are indices into `choices`.
    """

    name: str
    kind: str
    low: float
    high: float
    default: Value
    mean: float | None = None
    std: float | None = None
    artist_low: float | None = None
    artist_high: float | None = None
    choices: tuple[str, ...] = ()
    doc: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParamError(f"parameter '{self.name}': kind must be one of {KINDS}, got '{self.kind}'")
        if self.kind == "bool":
            object.__setattr__(self, "low", 0)
            object.__setattr__(self, "high", 1)
        if self.kind == "choice":
            if not self.choices:
                raise ParamError(f"parameter '{self.name}': a choice parameter needs choices")
            object.__setattr__(self, "low", 0)
            object.__setattr__(self, "high", len(self.choices) - 1)
        if not self.low <= self.high:
            raise ParamError(f"parameter '{self.name}': low {self.low} > high {self.high}")
        if self.artist_low is None:
            object.__setattr__(self, "artist_low", self.low)
        if self.artist_high is None:
            object.__setattr__(self, "artist_high", self.high)
        if not self.low <= self.artist_low <= self.artist_high <= self.high:
            raise ParamError(
                f"parameter '{self.name}': artist range [{self.artist_low}, {self.artist_high}] "
                f"must lie inside [{self.low}, {self.high}]"
            )
        if self.mean is None:
            object.__setattr__(self, "mean", 0.5 * (self.artist_low + self.artist_high))
        if self.std is None:
            object.__setattr__(self, "std", 0.35 * (self.artist_high - self.artist_low) or 1.0)
        object.__setattr__(self, "default", self.check(self.default, where="default"))

    @property
    def span(self) -> float:
        """Width of the artist range (1 for a fixed parameter, so normalising never divides by 0)."""
        return float(self.artist_high - self.artist_low) or 1.0

    @property
    def is_fixed(self) -> bool:
        return self.artist_low == self.artist_high

    def integer_grid(self, low: float | None = None, high: float | None = None) -> np.ndarray:
        """Every integer value from `low` to `high` (default and bounds: the artist range), normalised.

        What discrete searches scan (counts, choices, bools): one entry per value the generator renders.
        """
        lo = self.artist_low if low is None else max(low, self.artist_low)
        hi = self.artist_high if high is None else min(high, self.artist_high)
        return (np.arange(lo, hi + 1) - self.artist_low) / self.span

    def check(self, value: Any, where: str = "") -> Value:
        """Return `value` as this parameter's Python type, or raise a `ParamError` naming it."""
        label = f"parameter '{self.name}'" + (f" ({where})" if where else "")
        if isinstance(value, str) and self.kind == "choice":
            if value not in self.choices:
                raise ParamError(f"{label}: '{value}' is not one of {list(self.choices)}")
            return self.choices.index(value)
        if self.kind == "bool":
            if isinstance(value, (bool, np.bool_)) or value in (0, 1):
                return bool(value)
            raise ParamError(f"{label}: expected a bool, got {value!r}")
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ParamError(f"{label}: expected a {self.kind} number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ParamError(f"{label}: value {value} is not finite")
        if self.kind in ("int", "choice"):
            if float(value) != round(float(value)):
                raise ParamError(f"{label}: expected an integer, got {value}")
            value = int(round(float(value)))
        else:
            value = float(value)
        if not self.low <= value <= self.high:
            raise ParamError(f"{label}: {value} is outside its range [{self.low}, {self.high}]")
        return value

    def from_float(self, x: float) -> Value:
        """Convert a raw-unit float (e.g. from an optimiser) to this kind, rounding and clamping."""
        x = min(max(float(x), self.low), self.high)
        if self.kind == "bool":
            return bool(x >= 0.5)
        if self.kind in ("int", "choice"):
            return int(round(x))
        return x

    def to_json(self) -> dict[str, Any]:
        d = {
            "name": self.name,
            "kind": self.kind,
            "low": self.low,
            "high": self.high,
            "default": self.default,
            "mean": self.mean,
            "std": self.std,
            "artist_low": self.artist_low,
            "artist_high": self.artist_high,
        }
        if self.choices:
            d["choices"] = list(self.choices)
        if self.doc:
            d["doc"] = self.doc
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "ParamSpec":
        d = dict(d)
        d["choices"] = tuple(d.get("choices", ()))
        return cls(**d)


@dataclass(frozen=True)
class ParamSpace:
    """An ordered set of `ParamSpec`s; the order is the proxy's input order."""

    specs: tuple[ParamSpec, ...]
    _index: dict[str, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "specs", tuple(self.specs))
        index: dict[str, int] = {}
        for i, s in enumerate(self.specs):
            if s.name in index:
                raise ParamError(f"parameter '{s.name}' is declared twice")
            index[s.name] = i
        object.__setattr__(self, "_index", index)

    # -- container protocol -------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.specs)

    def __iter__(self):
        return iter(self.specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> ParamSpec:
        try:
            return self.specs[self._index[name]]
        except KeyError:
            raise ParamError(f"unknown parameter '{name}' (known: {', '.join(self.names)})") from None

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.specs]

    def index(self, name: str) -> int:
        self[name]
        return self._index[name]

    def subset(self, names: Iterable[str]) -> "ParamSpace":
        """The space restricted to `names`, in this space's order."""
        wanted = set(names)
        for n in wanted:
            self[n]
        return ParamSpace(tuple(s for s in self.specs if s.name in wanted))

    # -- raw-unit dictionaries ----------------------------------------------------------------
    def defaults(self) -> Params:
        return {s.name: s.default for s in self.specs}

    def validate(self, params: Mapping[str, Any] | None = None) -> Params:
        """Check a (possibly partial) dict and return it completed with defaults.

        Unknown names, wrong kinds and values outside the full range raise a `ParamError` that names
        the parameter.
        """
        params = dict(params or {})
        out = self.defaults()
        for name, value in params.items():
            out[name] = self[name].check(value)
        return out

    def clamp(self, params: Mapping[str, Any]) -> Params:
        """Clamp every value into its full range and convert it to its kind (unknown names fail)."""
        return {**self.defaults(), **{k: self[k].from_float(float(v)) for k, v in params.items()}}

    # -- arrays -------------------------------------------------------------------------------
    def to_array(self, params: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> np.ndarray:
        """Raw values as float64: shape (P,) for one dict, (N, P) for a sequence of dicts."""
        if isinstance(params, Mapping):
            full = self.validate(params)
            return np.array([float(full[s.name]) for s in self.specs], dtype=np.float64)
        return np.stack([self.to_array(p) for p in params]) if len(params) else np.zeros((0, len(self)))

    def from_array(self, array: np.ndarray) -> Params | list[Params]:
        """Inverse of `to_array`: integers rounded, bools thresholded, values clamped to range."""
        a = np.asarray(array, dtype=np.float64)
        if a.ndim == 2:
            return [self.from_array(row) for row in a]
        if a.shape != (len(self),):
            raise ParamError(f"expected {len(self)} values ({', '.join(self.names)}), got shape {a.shape}")
        return {s.name: s.from_float(x) for s, x in zip(self.specs, a)}

    def _lows_spans(self) -> tuple[np.ndarray, np.ndarray]:
        lows = np.array([s.artist_low for s in self.specs], dtype=np.float64)
        spans = np.array([s.span for s in self.specs], dtype=np.float64)
        return lows, spans

    def normalize(self, params: Mapping[str, Any] | Sequence[Mapping[str, Any]] | np.ndarray,
                  clip: bool = True) -> np.ndarray:
        """Map raw values (dicts or a raw array) to normalised space, [0, 1] over the artist range.

        Values outside the artist range land outside [0, 1] unless `clip` is set (the default).
        """
        raw = params if isinstance(params, np.ndarray) else self.to_array(params)
        lows, spans = self._lows_spans()
        out = (np.asarray(raw, dtype=np.float64) - lows) / spans
        return np.clip(out, 0.0, 1.0) if clip else out

    def denormalize_array(self, array: np.ndarray) -> np.ndarray:
        """Normalised → raw units as a float array, with no rounding (for relaxed optimisation)."""
        lows, spans = self._lows_spans()
        return np.asarray(array, dtype=np.float64) * spans + lows

    def denormalize(self, array: np.ndarray) -> Params | list[Params]:
        """Normalised → raw-unit dicts: integers rounded, bools thresholded, clamped to range."""
        return self.from_array(self.denormalize_array(array))

    # -- sampling -----------------------------------------------------------------------------
    def sample(self, n: int, seed: int, prior: str = "artist") -> list[Params]:
        """Draw `n` parameter dicts in raw units, deterministically from `seed`.

        `artist`: a normal(mean, std) truncated to the artist range, drawn by inverse CDF so that
        every parameter consumes exactly one uniform number (changing one spec leaves the other
        columns' draws alone). `uniform`: uniform over the artist range. Integers are drawn over
        [low − 0.5, high + 0.5] and rounded so the end values get their fair share.
        """
        if prior not in PRIORS:
            raise ParamError(f"prior must be one of {PRIORS}, got '{prior}'")
        if n < 0:
            raise ParamError(f"sample count must be non-negative, got {n}")
        rng = np.random.default_rng(seed)
        u = rng.random((n, len(self)))
        cols = [self._draw(s, u[:, j], prior) for j, s in enumerate(self.specs)]
        raw = np.stack(cols, axis=1) if cols else np.zeros((n, 0))
        return [self.from_array(row) for row in raw]

    @staticmethod
    def _draw(s: ParamSpec, u: np.ndarray, prior: str) -> np.ndarray:
        if s.kind == "bool":
            p = s.mean if prior == "artist" else 0.5
            lo, hi = int(s.artist_low), int(s.artist_high)
            return np.where(u < p, 1.0, 0.0).clip(lo, hi)
        lo, hi = float(s.artist_low), float(s.artist_high)
        if s.kind in ("int", "choice"):
            lo, hi = lo - 0.5 + 1e-9, hi + 0.5 - 1e-9
        if lo == hi:
            return np.full_like(u, lo)
        if prior == "uniform" or s.kind == "choice":
            x = lo + u * (hi - lo)
        else:
            a, b = ndtr((lo - s.mean) / s.std), ndtr((hi - s.mean) / s.std)
            q = np.clip(a + u * (b - a), 1e-12, 1 - 1e-12)
            x = np.clip(s.mean + s.std * ndtri(q), lo, hi)
        return np.rint(x) if s.kind in ("int", "choice") else x

    # -- identity -----------------------------------------------------------------------------
    def fingerprint(self) -> str:
        """A stable hash of names, kinds, full ranges and artist ranges (what normalisation uses)."""
        key = [[s.name, s.kind, float(s.low), float(s.high), float(s.artist_low), float(s.artist_high),
                list(s.choices)] for s in self.specs]
        return hashlib.sha256(json.dumps(key, separators=(",", ":")).encode()).hexdigest()[:16]

    def to_json(self) -> list[dict[str, Any]]:
        return [s.to_json() for s in self.specs]

    @classmethod
    def from_json(cls, items: Sequence[Mapping[str, Any]]) -> "ParamSpace":
        return cls(tuple(ParamSpec.from_json(d) for d in items))
