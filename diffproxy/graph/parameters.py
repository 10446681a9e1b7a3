"""The optimisable parameters of a graph, θ = (θ_g, θ_f), as normalised leaf tensors.

θ_g holds the generator nodes' parameters, θ_f the filter nodes'. Both live in [0, 1] over each
parameter's artist range: optimisers work in normalised space and project back after each step,
so one learning rate suits every parameter. θ_g may carry a batch dimension, [B, P_g], so that many generator parameter sets (an init
search) go through the graph in one evaluation. Everything not listed by a node's `optimize` is a
constant read from the graph.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import GraphError
from ..params import ParamSpace, ParamSpec, Value
from .model import GENERATOR, Graph


@dataclass(frozen=True)
class ParamRef:
    """One optimisable parameter: which node, which name, its spec."""

    node: str
    name: str
    spec: ParamSpec


class GraphParameters:
    """θ_g and θ_f of a graph, initialised from its current values.

    Values outside an artist range start outside [0, 1]; the first `project_()` clamps them.
    """

    def __init__(self, graph: Graph, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32):
        refs: dict[str, list[ParamRef]] = {"g": [], "f": []}
        for nid in graph.order:
            node = graph.nodes[nid]
            group = "g" if node.kind == GENERATOR else "f"
            refs[group] += [ParamRef(nid, name, node.space[name]) for name in node.optimize]
        self.refs_g: tuple[ParamRef, ...] = tuple(refs["g"])
        self.refs_f: tuple[ParamRef, ...] = tuple(refs["f"])
        self._column = {(r.node, r.name): ("g", j) for j, r in enumerate(self.refs_g)}
        self._column |= {(r.node, r.name): ("f", j) for j, r in enumerate(self.refs_f)}
        self.theta_g = self._initial(graph, self.refs_g, device, dtype)
        self.theta_f = self._initial(graph, self.refs_f, device, dtype)

    @staticmethod
    def _initial(graph: Graph, refs: tuple[ParamRef, ...], device, dtype) -> torch.Tensor:
        x = [(float(graph.params(r.node)[r.name]) - r.spec.artist_low) / r.spec.span for r in refs]
        return torch.tensor(x, device=device, dtype=dtype).requires_grad_(True)

    # -- structure ----------------------------------------------------------------------------
    def replace(self, theta_g: torch.Tensor | None = None, theta_f: torch.Tensor | None = None) -> "GraphParameters":
        """The same parameters with other θ tensors, e.g. θ_g of shape [B, P_g] for a batched search."""
        for name, t, refs in (("theta_g", theta_g, self.refs_g), ("theta_f", theta_f, self.refs_f)):
            if t is not None and (t.ndim not in (1, 2) or t.shape[-1] != len(refs)):
                raise GraphError(f"{name} must have shape [{len(refs)}] or [B, {len(refs)}], got {list(t.shape)}")
        out = copy.copy(self)
        out.theta_g = self.theta_g if theta_g is None else theta_g
        out.theta_f = self.theta_f if theta_f is None else theta_f
        return out

    @property
    def leaves(self) -> list[torch.Tensor]:
        """The non-empty θ tensors, for an optimiser."""
        return [t for t in (self.theta_g, self.theta_f) if t.shape[-1] > 0]

    @property
    def batch(self) -> int:
        """The batch size B of a batched θ, else 1."""
        sizes = {t.shape[0] for t in (self.theta_g, self.theta_f) if t.ndim == 2}
        if len(sizes) > 1:
            raise GraphError(f"theta_g and theta_f have different batch sizes {sorted(sizes)}")
        return sizes.pop() if sizes else 1

    def __contains__(self, key: tuple[str, str]) -> bool:
        return key in self._column

    def __len__(self) -> int:
        return len(self.refs_g) + len(self.refs_f)

    # -- values -------------------------------------------------------------------------------
    def normalized(self, node: str, name: str) -> torch.Tensor:
        """The normalised value of one parameter: shape [] or [B], differentiable."""
        group, j = self._column[(node, name)]
        return (self.theta_g if group == "g" else self.theta_f)[..., j]

    def raw(self, node: str, name: str) -> torch.Tensor:
        """The value in raw units (no rounding): artist_low + x · span, differentiable."""
        group, j = self._column[(node, name)]
        spec = (self.refs_g if group == "g" else self.refs_f)[j].spec
        return spec.artist_low + self.normalized(node, name) * spec.span

    def check_finite(self) -> None:
        """Raise a `GraphError` naming the first parameter whose value is NaN or Inf."""
        for refs, theta in ((self.refs_g, self.theta_g), (self.refs_f, self.theta_f)):
            bad = ~torch.isfinite(theta.detach())
            if bool(bad.any()):
                r = refs[int(bad.reshape(-1, len(refs)).any(0).nonzero()[0])]
                raise GraphError(f"node '{r.node}', parameter '{r.name}': value is NaN or Inf "
                                 f"(the optimisation diverged or the input was not finite)")

    def project_(self) -> None:
        """Clamp θ into [0, 1] in place, without gradient (call after each optimiser step)."""
        with torch.no_grad():
            for t in (self.theta_g, self.theta_f):
                t.clamp_(0.0, 1.0)

    def sample_g(self, n: int, seed: int = 0, prior: str = "artist") -> torch.Tensor:
        """`n` draws of θ_g, shape [n, P_g], from each generator node's prior (node k uses seed + k)."""
        cols = np.zeros((n, len(self.refs_g)))
        nodes = list(dict.fromkeys(r.node for r in self.refs_g))
        for k, nid in enumerate(nodes):
            refs = [(j, r) for j, r in enumerate(self.refs_g) if r.node == nid]
            space = ParamSpace(tuple(r.spec for _, r in refs))
            draws = space.normalize(space.sample(n, seed=seed + k, prior=prior))
            for i, (j, _) in enumerate(refs):
                cols[:, j] = draws[:, i]
        return torch.tensor(cols, dtype=self.theta_g.dtype, device=self.theta_g.device)

    # -- back to the graph --------------------------------------------------------------------
    def to_raw(self, index: int = 0) -> dict[str, dict[str, Value]]:
        """{node: {param: value}} in raw units, integers rounded, for batch row `index`."""
        out: dict[str, dict[str, Value]] = {}
        for refs, theta in ((self.refs_g, self.theta_g), (self.refs_f, self.theta_f)):
            row = theta.detach().double().cpu()
            row = row[index] if row.ndim == 2 else row
            for r, x in zip(refs, row.tolist()):
                out.setdefault(r.node, {})[r.name] = r.spec.from_float(r.spec.artist_low + x * r.spec.span)
        return out

    def write_to(self, graph: Graph, index: int = 0) -> None:
        """Store the current values (batch row `index`) as the graph's parameters."""
        for node, values in self.to_raw(index).items():
            graph.set_params(node, values)
