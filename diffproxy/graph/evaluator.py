"""Topological evaluation of a material graph into SVBRDF maps.

Generator nodes run the real generator (numpy, θ rounded, not differentiable, cached per θ), its
proxy (differentiable in θ_g, normalised and relaxed) or its exact version (`render_torch`: the real
generator's image, differentiable in the continuous θ_g, counts rounded); the choice is each node's
`mode` and can be switched at any time with `Graph.set_mode`. Filter nodes call their registered
pure torch function. A batched θ evaluates B parameter sets at once.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable, Iterable, Mapping

import numpy as np
import torch
from torch import nn

from ..errors import DiffproxyError, GraphError
from .memory import CACHE_BYTES, check_fits
from .model import GENERATOR, MAPS, Graph, Node
from .parameters import GraphParameters
from .placement import place
from .resample import resample_wrap

ProxyLoader = Callable[[str], nn.Module]

MAP_CHANNELS = {"basecolor": 3, "normal": 3, "roughness": 1, "metallic": 1, "height": 1}
# What a map the graph leaves out takes: the renderer's defaults (flat, fully rough, dielectric).
MAP_DEFAULTS = {"basecolor": (0.0, 0.0, 0.0), "normal": (0.5, 0.5, 1.0), "roughness": (1.0,),
                "metallic": (0.0,), "height": (0.0,)}


def default_proxy_loader(name: str) -> nn.Module:
    """`diffproxy.proxy.load`, imported on first use so graphs without proxies never need it."""
    try:
        from ..proxy import load
    except ImportError as e:
        raise DiffproxyError(f"the proxy package is not available ({e})") from None
    return load(name)


class Evaluator:
    """Evaluates one graph; holds its loaded proxies and a cache of the images that depend on
    constants only (real generator renders per θ, fixed noise sources).

    `memory_limit` (bytes) overrides the free-memory figure the early memory check compares its
    estimate with; `check_finite` names the first node whose output is NaN or Inf.
    """

    def __init__(self, graph: Graph, proxy_loader: ProxyLoader | None = None, device: torch.device | str = "cpu",
                 dtype: torch.dtype = torch.float32, memory_limit: int | None = None, check_finite: bool = True,
                 cache_bytes: int = CACHE_BYTES):
        self.graph = graph
        self.device = torch.device(device)
        self.dtype = dtype
        self.memory_limit = memory_limit
        self.check_finite = check_finite
        self._proxy_loader = proxy_loader or default_proxy_loader
        self._proxies: dict[str, nn.Module] = {}
        self._cache: OrderedDict[tuple, torch.Tensor] = OrderedDict()
        self._cache_bytes = cache_bytes
        self._cached_bytes = 0   # what `_cache` holds: kept as it changes, not summed per image (a scan
                                 # caches thousands of renders, and summing them each time was quadratic)

    def proxy(self, node_id: str) -> nn.Module:
        """The node's proxy, loaded and checked now (a `GraphError` naming the node if it cannot be)."""
        return self._proxy(self.graph.nodes[node_id])

    def parameters(self) -> GraphParameters:
        """θ = (θ_g, θ_f) initialised from the graph's current values, on this evaluator's device."""
        return GraphParameters(self.graph, self.device, self.dtype)

    # -- evaluation ---------------------------------------------------------------------------
    def outputs(self, theta: GraphParameters | None = None, res: int | None = None,
                overrides: Mapping[str, torch.Tensor] | None = None,
                nodes: Iterable[str] | None = None) -> dict[str, torch.Tensor]:
        """Evaluate nodes in topological order; returns {node id: image [B, C, res, res]}.

        `nodes` limits the work to those nodes and what feeds them (default: what the outputs need);
        `overrides` supplies some nodes' images instead of computing them (timing, tests).
        Without `theta` every parameter is the graph's constant.
        """
        res = int(res or self.graph.resolution)
        batch = theta.batch if theta is not None else 1
        check_fits(self.graph.name, len(self.graph.nodes), res, batch, torch.is_grad_enabled(), self.dtype,
                   self.device, self.memory_limit)
        if theta is not None:
            theta.check_finite()
        overrides = dict(overrides or {})
        wanted = set(nodes) if nodes is not None else set(self.graph.outputs.values())
        needed = self._ancestors(wanted, set(overrides))
        uses = {nid: 0 for nid in needed}
        for nid in needed:
            if nid not in overrides:
                for src in self.graph.nodes[nid].inputs.values():
                    uses[src] += 1
        values: dict[str, torch.Tensor] = {}
        totals: list[tuple[str, torch.Tensor]] = []      # one sum per node: NaN/Inf survive a sum
        for nid in self.graph.order:
            if nid not in needed:
                continue
            node = self.graph.nodes[nid]
            if nid in overrides:
                out = overrides[nid]
            elif node.kind == GENERATOR:
                out = self._generator(node, theta, res, batch)
            elif _is_fixed_source(node):
                out = self._fixed_source(node, res)
            else:
                out = self._filter(node, values, theta, res, batch)
            values[nid] = self._checked(node, out, res, batch)
            if self.check_finite:
                totals.append((nid, out.detach().sum()))
            if not torch.is_grad_enabled():
                self._release(node, values, uses, wanted, overrides)
        if totals:
            self._check_finite(totals, overrides)
        return {nid: values[nid] for nid in values if nid in wanted}

    def maps(self, theta: GraphParameters | None = None, res: int | None = None,
             overrides: Mapping[str, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """The five SVBRDF maps [B, C, res, res]: basecolor (3, sRGB), normal (3), roughness,
        metallic, height (1); a map the graph does not define takes the renderer default."""
        res = int(res or self.graph.resolution)
        values = self.outputs(theta, res, overrides)
        batch = max((v.shape[0] for v in values.values()), default=1)
        out: dict[str, torch.Tensor] = {}
        for name in MAPS:
            nid = self.graph.outputs.get(name)
            if nid is None:
                default = torch.tensor(MAP_DEFAULTS[name], device=self.device, dtype=self.dtype)
                out[name] = default.view(1, -1, 1, 1).expand(batch, -1, res, res)
                continue
            img = values[nid]
            want, have = MAP_CHANNELS[name], img.shape[1]
            if name == "basecolor" and have == 1:
                img = img.expand(-1, 3, -1, -1)
            elif have != want:
                raise GraphError(f"graph '{self.graph.name}': output '{name}' (node '{nid}') has {have} "
                                 f"channel(s), expected {want}")
            out[name] = img.expand(batch, -1, -1, -1)
        return out

    # -- nodes --------------------------------------------------------------------------------
    def _ancestors(self, wanted: set[str], stop: set[str]) -> set[str]:
        seen: set[str] = set()
        todo = list(wanted)
        while todo:
            nid = todo.pop()
            if nid in seen:
                continue
            if nid not in self.graph.nodes:
                raise GraphError(f"graph '{self.graph.name}' has no node '{nid}'")
            seen.add(nid)
            if nid not in stop:
                todo += self.graph.nodes[nid].inputs.values()
        return seen

    def _generator(self, node: Node, theta: GraphParameters | None, res: int, batch: int) -> torch.Tensor:
        mode = self.graph.mode(node.id)
        if mode == "proxy":
            out = self._proxy_output(node, theta, res, batch)
        elif mode == "exact":
            out = self._exact_output(node, theta, res, batch)
        else:
            out = self._real_output(node, theta, res, batch)
        return place(out, self.graph.placement(node.id))

    def _exact_output(self, node: Node, theta: GraphParameters | None, res: int, batch: int) -> torch.Tensor:
        """The exact generator at θ in raw units (discrete values rounded by `render_torch`), one
        vectorised render per group of equal counts, differentiable in the continuous θ_g."""
        params: dict[str, Any] = dict(self.graph.params(node.id))
        if theta is not None:
            params |= {name: theta.raw(node.id, name).expand(batch) for name in node.optimize
                       if (node.id, name) in theta}
        try:
            img = node.definition.render_torch(params, res, self.graph.generator_seed(node.id), self.device)
        except DiffproxyError as e:
            raise GraphError(f"node '{node.id}' ({node.type}) in exact mode: {e}") from None
        return (img if img.ndim == 3 else img[None]).unsqueeze(1).to(self.dtype)

    def _real_output(self, node: Node, theta: GraphParameters | None, res: int, batch: int) -> torch.Tensor:
        """The real generator at θ rounded; one render per distinct parameter set, cached."""
        base = self.graph.params(node.id)
        columns = {name: np.broadcast_to(theta.raw(node.id, name).detach().double().cpu().numpy(), (batch,))
                   for name in node.optimize if theta is not None and (node.id, name) in theta}
        rows = [{**base, **{n: node.space[n].from_float(v[b]) for n, v in columns.items()}} for b in range(batch)]
        seed = self.graph.generator_seed(node.id)
        keys = [(node.type, seed, res, tuple(r[n] for n in node.space.names)) for r in rows]
        missing = list(dict.fromkeys(k for k in keys if k not in self._cache))
        if missing:
            params = [rows[keys.index(k)] for k in missing]
            try:
                images = node.definition.render_batch(params, res, seed)
            except DiffproxyError as e:
                raise GraphError(f"node '{node.id}' ({node.type}): {e}") from None
            for k, img in zip(missing, images):
                self._remember(k, torch.from_numpy(np.ascontiguousarray(img)).to(self.device, self.dtype))
        for k in keys:
            self._cache.move_to_end(k)
        return torch.stack([self._cache[k] for k in keys]).unsqueeze(1)

    def _remember(self, key: tuple, img: torch.Tensor) -> None:
        if key in self._cache:
            self._cached_bytes -= _bytes(self._cache.pop(key))
        self._cache[key] = img
        self._cached_bytes += _bytes(img)
        while self._cached_bytes > self._cache_bytes and len(self._cache) > 1:
            _, old = self._cache.popitem(last=False)
            self._cached_bytes -= _bytes(old)

    def _proxy(self, node: Node) -> nn.Module:
        if node.id not in self._proxies:
            name = self.graph.proxy_name(node.id)
            try:
                proxy = self._proxy_loader(name)
            except (DiffproxyError, OSError) as e:
                raise GraphError(f"node '{node.id}' ({node.type}) is in proxy mode but its proxy '{name}' "
                                 f"cannot be loaded: {e}. Train one or set the node's mode to 'real'") from None
            if proxy.space.fingerprint() != node.space.fingerprint():
                raise GraphError(f"node '{node.id}': proxy '{name}' was trained on another parameter space "
                                 f"(fingerprint {proxy.space.fingerprint()}, generator '{node.type}' has "
                                 f"{node.space.fingerprint()})")
            seed = self.graph.generator_seed(node.id)
            if int(proxy.seed) != seed:
                raise GraphError(f"node '{node.id}': proxy '{name}' imitates generator seed {proxy.seed} but the "
                                 f"node uses seed {seed}; set the node's \"seed\" to {proxy.seed}")
            self._proxies[node.id] = proxy.to(self.device, self.dtype).eval()
        return self._proxies[node.id]

    def _proxy_output(self, node: Node, theta: GraphParameters | None, res: int, batch: int) -> torch.Tensor:
        """The proxy at θ (normalised, continuous), resampled on the torus to the graph resolution."""
        proxy = self._proxy(node)
        constants = torch.tensor(node.space.normalize(self.graph.params(node.id)), device=self.device,
                                 dtype=self.dtype)
        cols = [theta.normalized(node.id, s.name).expand(batch)
                if theta is not None and (node.id, s.name) in theta else constants[j].expand(batch)
                for j, s in enumerate(node.space)]
        x = torch.stack(cols, dim=1).clamp(0.0, 1.0) if cols else constants.new_zeros((batch, 0))
        return resample_wrap(proxy(x), res)

    def _filter(self, node: Node, values: Mapping[str, torch.Tensor], theta: GraphParameters | None,
                res: int, batch: int) -> torch.Tensor:
        params: dict[str, Any] = {}
        current = self.graph.params(node.id)
        for spec in node.space:
            value = current[spec.name]
            if theta is not None and (node.id, spec.name) in theta:
                params[spec.name] = theta.raw(node.id, spec.name)
            elif spec.kind == "float":
                params[spec.name] = torch.tensor(float(value), device=self.device, dtype=self.dtype)
            else:
                params[spec.name] = value
        inputs = {slot: _batched(values[src], batch) for slot, src in node.inputs.items()}
        try:
            return node.definition.fn(inputs, params, res)
        except DiffproxyError as e:
            raise GraphError(f"node '{node.id}' ({node.type}): {e}") from None

    def _fixed_source(self, node: Node, res: int) -> torch.Tensor:
        """A noise source depends only on its constant parameters: computed once per resolution."""
        key = (node.type, res, tuple(self.graph.params(node.id).values()))
        if key not in self._cache:
            self._remember(key, self._filter(node, {}, None, res, 1).detach())
        self._cache.move_to_end(key)
        return self._cache[key]

    @staticmethod
    def _checked(node: Node, out: Any, res: int, batch: int) -> torch.Tensor:
        if not (torch.is_tensor(out) and out.ndim == 4 and out.shape[1] in (1, 3)
                and tuple(out.shape[-2:]) == (res, res) and out.shape[0] in (1, batch)):
            shape = list(out.shape) if torch.is_tensor(out) else type(out).__name__
            raise GraphError(f"node '{node.id}' ({node.type}) gave {shape}, expected an image "
                             f"[{batch} or 1, 1 or 3, {res}, {res}]")
        return out

    def _check_finite(self, totals: list[tuple[str, torch.Tensor]], overrides: Mapping[str, torch.Tensor]) -> None:
        """Name the first node, in evaluation order, whose output holds NaN or Inf (one sync in all)."""
        bad = ~torch.isfinite(torch.stack([t for _, t in totals]))
        if bool(bad.any()):
            nid = totals[int(bad.nonzero()[0])][0]
            node = self.graph.nodes[nid]
            what = f"node '{nid}' ({node.type})" + (" override" if nid in overrides else "")
            raise GraphError(f"{what} produced NaN or Inf values from finite inputs and parameters")

    @staticmethod
    def _release(node: Node, values: dict[str, torch.Tensor], uses: dict[str, int], keep: set[str],
                 overrides: Mapping[str, torch.Tensor]) -> None:
        """Without autograd, drop an image once its last consumer has run (lower peak memory)."""
        if node.id in overrides:
            return
        for src in node.inputs.values():
            uses[src] -= 1
            if uses[src] == 0 and src not in keep:
                values.pop(src, None)


def _bytes(img: torch.Tensor) -> int:
    return img.numel() * img.element_size()


def _is_fixed_source(node: Node) -> bool:
    return not node.inputs and not node.definition.optimizable


def _batched(img: torch.Tensor, batch: int) -> torch.Tensor:
    return img if img.shape[0] == batch else img.expand(batch, -1, -1, -1)
