"""The step network's decision for one heightmap: the primitive and pixel with the highest Q over both
maps (infeasible pixels masked) and that pixel's parameters, the mean when greedy, a sample otherwise.
Used by the learner's exploration and, through :class:`HybridSACPolicy`, by greedy decisions."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch

from picking.action_space import Primitive

from .model import PRIMITIVES, squashed_gaussian


class Decision(NamedTuple):
    """What :meth:`HybridSAC.act` returns (unpacks as a 6-tuple)."""

    primitive: Primitive
    row: int
    col: int
    params: np.ndarray  # normalized [-1, 1], length |a^primitive|; denormalize with action_space.denormalize
    q_value: float  # Q of (pixel, params): a success probability for the last step network, else a real value
    q_maps: dict[Primitive, np.ndarray]  # (H, W) greedy Q map per primitive, infeasible pixels = -inf


@torch.no_grad()
def decide(agent, heightmap: Any, feasible_masks: Any = None, t: int = 0, greedy: bool = True,
           bf16: bool | None = None, maps: dict | None = None) -> Decision:
    """The decision of ``agent`` (a :class:`HybridSAC`) for one heightmap (4, H, W) (or (1, 4, H, W) / (H, W, 4)).

    ``feasible_masks``: (2, H, W) bool indexed by primitive, or {Primitive: (H, W)}; if they exclude every
    pixel of both primitives they are ignored. ``bf16`` overrides the configured precision. ``maps``: this
    heightmap's ``predict_maps(..., t=t, keep_embedding=True)``, already computed (for the feasibility
    masks), so the networks do not run a second time."""
    x = agent._heightmaps(heightmap)
    if x.shape[0] != 1:
        raise ValueError(f"act takes one heightmap, got a batch of {x.shape[0]}")
    shape = tuple(x.shape[-2:])
    masks = feasible_mask_tensor(feasible_masks, shape, agent.device)
    if masks is not None and not bool(masks.any()):
        masks = None
    k = agent.networks.network_index(t)
    networks = agent.inference_networks(bf16)
    if maps is None:
        maps = networks.q_maps(x, k)
    q_maps = {}
    best = (-math.inf, None, 0, 0)
    for p in PRIMITIVES:
        q = maps[p]["q"][0].float()
        if masks is not None:
            q = q.masked_fill(~masks[int(p)], -math.inf)
        q_maps[p] = q.cpu().numpy()
        flat = int(torch.argmax(q))
        value = float(q.flatten()[flat])
        if best[1] is None or value > best[0]:
            best = (value, p, flat // shape[1], flat % shape[1])
    q_value, primitive, row, col = best
    if greedy:
        params = maps[primitive]["action"][0, :, row, col].float()
    else:
        mean = maps[primitive]["mean"][0, :, row, col]
        log_std = maps[primitive]["log_std"][0, :, row, col]
        params, _ = squashed_gaussian(mean, log_std, False, agent.act_generator)
        pixel = torch.tensor([[row, col]], device=agent.device)  # the critic needs only this pixel
        raw = networks.fcn(k, primitive).query(maps[primitive]["embedding"], pixel, params[None].to(agent.device))
        q_value = float(agent.networks.q_value(k, raw)[0])
    return Decision(primitive, int(row), int(col), params.cpu().numpy().astype(np.float64), q_value, q_maps)


def feasible_mask_tensor(feasible_masks: Any, shape: tuple[int, int], device) -> torch.Tensor | None:
    """(2, H, W) bool indexed by primitive, from an array or a {Primitive | int | name: (H, W)} dict."""
    if feasible_masks is None:
        return None
    if isinstance(feasible_masks, dict):
        out = torch.ones((len(PRIMITIVES), *shape), dtype=torch.bool)
        for key, mask in feasible_masks.items():
            p = Primitive[key.upper()] if isinstance(key, str) else Primitive(int(key))
            if mask is not None:
                out[int(p)] = torch.as_tensor(np.asarray(mask, dtype=bool))
        return out.to(device)
    return torch.as_tensor(np.asarray(feasible_masks, dtype=bool)).reshape(len(PRIMITIVES), *shape).to(device)
