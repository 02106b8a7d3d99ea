"""What the Berscheid learner and its greedy policy share: scoring pixels and classes with the networks,
feasibility in score order, the grasp-or-shift rule."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import torch

from picking.action_space import HEIGHTMAP_SHAPE, Primitive
from picking.perception import object_pixels
from picking.primitives import Action

from .configuration import BerscheidConfig, DiscreteActions
from .model import BerscheidNetworks

POLICY_FORMAT = "picking.berscheid"
VERSION = 1
PRIMITIVES = (Primitive.GRASP, Primitive.SHIFT)
FAILED_RADIUS = 2  # cells: a candidate this close to one of its class that failed the exact check is skipped
REACH_SLICE = 32  # candidates per reachability lookup in the search (512 cost ~15 ms, 32 ~1 ms)


# ---------------------------------------------------------------------- shared decision logic
def _top_order(values: np.ndarray, n: int) -> np.ndarray:
    """Indices of the ``n`` largest ``values``, largest first (ties by index)."""
    if n >= len(values):
        return np.argsort(-values, kind="stable")
    top = np.argpartition(-values, n - 1)[:n]
    return top[np.lexsort((top, -values[top]))]


class _Scorer:
    """Networks + discrete actions + feasibility search; shared by the learner and the greedy policy."""

    def __init__(self, config: BerscheidConfig, validator, seed: int):
        self.config = cfg = config
        self.validator = validator
        self.actions = DiscreteActions(cfg)
        self.device = torch.device(cfg.device)
        self.use_bf16 = cfg.resolved_bf16()
        with torch.random.fork_rng(devices=[]):  # seed the init without touching the global RNG
            torch.manual_seed(int(seed))
            self.networks = BerscheidNetworks(cfg)
        self.networks.to(self.device)
        if cfg.channels_last:
            self.networks.to(memory_format=torch.channels_last)
        self.generator = torch.Generator().manual_seed(int(seed))
        self.last_q_maps: dict[Primitive, np.ndarray] = {}
        self.last_decision: dict[str, Any] = {}

    def _autocast(self):
        if not self.use_bf16:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)

    def _tensor(self, heightmaps: np.ndarray) -> torch.Tensor:
        x = torch.as_tensor(np.asarray(heightmaps, dtype=np.float32))
        if x.dim() == 3:
            x = x.unsqueeze(0)
        x = x.to(self.device)
        if self.config.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return x

    @torch.no_grad()
    def score_maps(self, heightmap: np.ndarray) -> dict[Primitive, np.ndarray]:
        """{GRASP: (yaw_bins*widths, H, W) probabilities, SHIFT: (directions, H, W) values}, float32."""
        self.networks.eval()
        x = self._tensor(heightmap)
        with self._autocast():
            g = self.networks.grasp_probability(x)[0]
            s = self.networks.shift_value(x)[0]
        return {Primitive.GRASP: g.float().cpu().numpy(), Primitive.SHIFT: s.float().cpu().numpy()}

    @torch.no_grad()
    def grasp_maps(self, heightmaps: np.ndarray) -> np.ndarray:
        self.networks.eval()
        with self._autocast():
            return self.networks.grasp_probability(self._tensor(heightmaps)).float().cpu().numpy()

    # ----- candidate search
    def _batch_ok(self, primitive: Primitive, flat: np.ndarray, heightmap: np.ndarray) -> np.ndarray:
        """Batch feasibility of flat (class, row, col) indices."""
        if self.validator is None:
            return np.ones(len(flat), bool)
        k, rows, cols = np.unravel_index(flat, (self.config.classes(primitive), *heightmap.shape[-2:]))
        params = self.actions.params[primitive][k]
        return np.asarray(self.validator.batch_feasible(primitive, params, heightmap, np.stack([rows, cols], 1)))

    def _action(self, primitive: Primitive, flat: int, shape, q: float | None = None,
                source: str = "berscheid") -> Action:
        k, row, col = np.unravel_index(int(flat), (self.config.classes(primitive), *shape))
        return Action(Primitive(primitive), int(row), int(col), self.actions.to_params(primitive, int(k)),
                      q_value=q, source=source)

    def feasible_in_order(self, primitive: Primitive, order: np.ndarray, heightmap: np.ndarray,
                          count: int = 1) -> list[int]:
        """The first ``count`` batch-feasible flat indices of ``order`` (searching at most max_candidates)."""
        cfg = self.config
        found: list[int] = []
        limit = min(len(order), cfg.max_candidates)
        for start in range(0, limit, cfg.candidate_chunk):
            chunk = order[start:min(start + cfg.candidate_chunk, limit)]
            ok = self._batch_ok(primitive, chunk, heightmap)
            found.extend(int(i) for i in chunk[ok][: count - len(found)])
            if len(found) >= count:
                break
        return found

    def pick(self, primitive: Primitive, order: np.ndarray, heightmap: np.ndarray, count: int = 1,
             checks: int | None = None) -> int | None:
        """A feasible flat index from the candidates ``order`` (best first), None when none passes.

        The batch-feasible candidates are searched in score order (``count > 1``, top-k sampling: the first
        ``count`` of them in random order first). Those the reachability map rejects are skipped without an
        exact check, and so are those of a class that failed it within FAILED_RADIUS cells (its neighbours
        mostly fail for the same reason: the checks go to other places); the exact check is given at most
        ``exact_checks`` (``shift_exact_checks``) of the rest. Before, the first
        ``exact_checks`` batch-feasible candidates were all it tried, and when none passed, the first of them
        ran anyway: the env rejected it, nothing moved, and the next decision chose it again until the
        episode's failure limit (30 of 33 decisions of the trained baseline on 3 randomized bins).
        """
        cfg = self.config
        shape = heightmap.shape[-2:]
        if checks is None:
            checks = cfg.exact_checks if primitive == Primitive.GRASP else cfg.shift_exact_checks
        checks = max(checks, 1)
        failed: list[tuple[int, int, int]] = []  # (class, row, col) that failed the exact check
        shuffle = count > 1
        limit = min(len(order), cfg.max_candidates)
        for start in range(0, limit, cfg.candidate_chunk):
            chunk = order[start:min(start + cfg.candidate_chunk, limit)]
            flats = chunk[self._batch_ok(primitive, chunk, heightmap)]
            if shuffle and len(flats):
                k = min(count, len(flats))
                flats = np.concatenate([flats[:k][torch.randperm(k, generator=self.generator).numpy()], flats[k:]])
                shuffle = False
            if self.validator is None:
                if len(flats):
                    return int(flats[0])
                continue
            for lo in range(0, len(flats), REACH_SLICE):  # the first few usually decide: look up no more
                part = flats[lo:lo + REACH_SLICE]
                actions = [self._action(primitive, flat, shape) for flat in part]
                for flat, action, reachable in zip(part, actions, self.validator.reachable_actions(actions, heightmap)):
                    k = int(flat) // (shape[0] * shape[1])
                    if not reachable or any(k == k2 and max(abs(action.row - r), abs(action.col - c)) <= FAILED_RADIUS
                                            for k2, r, c in failed):
                        continue
                    if self.validator.check(action, heightmap).feasible:
                        return int(flat)
                    failed.append((k, action.row, action.col))
                    if len(failed) == checks:
                        return None
        return None

    def random_order(self, primitive: Primitive, mask: np.ndarray | None) -> np.ndarray:
        """All flat candidates in random order, restricted to ``mask`` pixels when it has any."""
        k = self.config.classes(primitive)
        h, w = HEIGHTMAP_SHAPE
        pixels = np.flatnonzero(mask.ravel()) if mask is not None and mask.any() else np.arange(h * w)
        flat = (np.arange(k)[:, None] * (h * w) + pixels[None, :]).ravel()
        perm = torch.randperm(len(flat), generator=self.generator).numpy()
        return flat[perm[: self.config.max_candidates]]

    def decide(self, obs, explore_epsilon: float | None, grasp_only: bool, top_k: int = 1, memory=None) -> Action:
        """The decision rule; ``explore_epsilon`` None = greedy. ``memory`` (an ``EpisodeMemory``, greedy
        only): candidates tried in this scene (``tabu``) and then those like a failed action
        (``failed_pose_memory``) go after the others, and when nothing passes, ``stuck_exact_checks`` more
        exact checks go down the whole map's score order before the rejected grasp."""
        cfg = self.config
        heightmap = np.asarray(obs.heightmap, dtype=np.float32)
        shape = heightmap.shape[-2:]
        scores = self.score_maps(heightmap)
        self.last_q_maps = {p: scores[p].max(0) for p in PRIMITIVES}
        exploring = explore_epsilon is not None
        uniform = exploring and float(torch.rand((), generator=self.generator)) < explore_epsilon
        force_shift = (exploring and not grasp_only
                       and float(torch.rand((), generator=self.generator)) < cfg.explore_shift_probability)

        orders: dict[Primitive, np.ndarray] = {}
        preferred = object_pixels(getattr(obs, "mask", None), cfg.object_margin_cells) if cfg.act_on_objects else None

        def order(p: Primitive) -> np.ndarray:  # best first, only as far as the search may go
            if p not in orders:
                key = scores[p]
                if preferred is not None:  # scores lie in [-1, 1]: -3 puts every other pixel after them
                    key = np.where(preferred[None], key, key - 3.0)
                orders[p] = _top_order(key.ravel(), cfg.max_candidates)
                if memory is not None:
                    orders[p] = self._remembered_last(p, orders[p], memory, shape)
            return orders[p]

        # The threshold rule reads the best batch-feasible grasp; the exact check is for the chosen action.
        first = self.feasible_in_order(Primitive.GRASP, order(Primitive.GRASP), heightmap, 1)
        best_grasp_q = float(scores[Primitive.GRASP].ravel()[first[0]]) if first else 0.0
        want_shift = not grasp_only and (force_shift or best_grasp_q < cfg.grasp_threshold)
        primitive = Primitive.SHIFT if want_shift else Primitive.GRASP

        def choose(p: Primitive) -> int | None:
            if uniform:
                mask = getattr(obs, "mask", None) if cfg.explore_on_mask else None
                flat = self.pick(p, self.random_order(p, mask), heightmap)
                if flat is None and mask is not None and mask.any():  # nothing feasible on the objects
                    flat = self.pick(p, self.random_order(p, None), heightmap)
                return flat
            if exploring and top_k > 1:
                return self.pick(p, order(p), heightmap, count=top_k)
            return self.pick(p, order(p), heightmap)

        flat = choose(primitive)
        if flat is None and not grasp_only:  # nothing of this primitive passes: the other one
            other = Primitive.GRASP if primitive == Primitive.SHIFT else Primitive.SHIFT
            flat_other = choose(other)
            if flat_other is not None:
                primitive, flat = other, flat_other
        if flat is None and memory is not None and cfg.stuck_exact_checks > 0:  # its next-best feasible action
            for p in PRIMITIVES if not grasp_only else (Primitive.GRASP,):
                whole = _top_order(scores[p].ravel(), cfg.max_candidates)
                flat = self.pick(p, self._remembered_last(p, whole, memory, shape), heightmap,
                                 checks=cfg.stuck_exact_checks)
                if flat is not None:
                    primitive = p
                    break
        if flat is None:  # nothing feasible at all: the best-scoring grasp (the env will reject it)
            primitive, flat = Primitive.GRASP, int(order(Primitive.GRASP)[0])
        q = float(scores[primitive].ravel()[flat])
        source = "random" if uniform else "berscheid"
        self.last_decision = {"primitive": primitive.name.lower(), "best_grasp_q": best_grasp_q,
                              "uniform": bool(uniform), "forced_shift": bool(force_shift)}
        return self._action(primitive, flat, shape, q=q, source=source)

    def _remembered_last(self, primitive: Primitive, order: np.ndarray, memory, shape) -> np.ndarray:
        """``order`` with candidates tried in this scene last, before them those like a failed action (each
        group in score order)."""
        if not memory.tried and not memory.failed:
            return order
        k, rows, cols = np.unravel_index(order, (self.config.classes(primitive), *shape))
        tried = memory.tried_mask(primitive, rows, cols)
        failed = memory.like_failed(primitive, self.actions.params[primitive][k], np.stack([rows, cols], 1))
        return order[np.lexsort((np.arange(len(order)), failed, tried))]

    # ----- shift reward
    def window_max(self, grasp: np.ndarray, heightmap: np.ndarray, row: int, col: int) -> float:
        """Max grasp probability within +-shift_window cells of (row, col) (feasible grasps only, if set)."""
        w = self.config.shift_window
        h_, w_ = grasp.shape[-2:]
        r0, r1 = max(row - w, 0), min(row + w + 1, h_)
        c0, c1 = max(col - w, 0), min(col + w + 1, w_)
        if r0 >= r1 or c0 >= c1:
            return 0.0
        window = np.full(grasp.shape, -np.inf, np.float32)
        window[:, r0:r1, c0:c1] = grasp[:, r0:r1, c0:c1]
        if not self.config.shift_reward_feasible_only or self.validator is None:
            return float(window.max())
        flat_values = window.ravel()
        n = (r1 - r0) * (c1 - c0) * grasp.shape[0]
        found = self.feasible_in_order(Primitive.GRASP, _top_order(flat_values, n), heightmap, 1)
        return float(flat_values[found[0]]) if found else 0.0

    def shift_reward(self, heightmap: np.ndarray, next_heightmap: np.ndarray, row: int, col: int) -> float:
        """Change of the max grasp probability near (row, col) from ``heightmap`` to ``next_heightmap``."""
        maps = self.grasp_maps(np.stack([np.asarray(heightmap, np.float32), np.asarray(next_heightmap, np.float32)]))
        before = self.window_max(maps[0], np.asarray(heightmap, np.float32), row, col)
        after = self.window_max(maps[1], np.asarray(next_heightmap, np.float32), row, col)
        return float(np.clip(after - before, -1.0, 1.0))
