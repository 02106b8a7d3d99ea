"""Learner and greedy policy of the Berscheid et al. (IROS 2019) shift-and-grasp baseline.

Read top to bottom:

1. **Scores.** The grasp network gives a success probability per pixel and (yaw, width) class, the shift
   network a predicted grasp improvement per pixel and push direction (:mod:`.model`).
2. **Decision** (:meth:`BerscheidLearner.act`, :meth:`BerscheidPolicy.act`): the best *feasible* grasp
   (candidates in score order, pixels of the object mask first with ``act_on_objects``, through
   :meth:`Validator.batch_feasible`, then the exact check of the first few); if its probability is below
   ``grasp_threshold`` (and shifting is allowed) the best feasible shift instead. While exploring, with
   probability epsilon (linear schedule) a uniformly random feasible action (at object-mask pixels when
   there are any), otherwise one of the ``explore_top_k`` best.
3. **Rewards** (:meth:`BerscheidLearner.add`): a grasp's reward is its success (0/1); a shift's is
   ``max_window P_grasp(s') - max_window P_grasp(s)`` in [-1, 1], the change of the highest grasp
   probability within +-``shift_window`` cells of the shift pixel, computed with the current grasp
   network before and after the shift (their code: ``probend - probstart`` around the push pose). With
   ``shift_reward_feasible_only`` the max runs over batch-feasible grasps only. A shift that validation
   rejected (nothing moved) gets 0.
4. **Update** (:meth:`BerscheidLearner.update`): one Adam step of the grasp network (BCE of the logit at
   the executed pixel and class against the reward) on a batch with half successes and half failures,
   and one of the shift network (MSE of tanh output vs the shift reward; half positive, half non-positive
   rewards), each on a randomly mirrored copy of the batch (classes remapped).

Files: :meth:`export_policy` writes ``{"format": "picking.berscheid", "version": 1, "config", "networks",
"metadata"}``; :func:`load_berscheid_policy` reads it back into a :class:`BerscheidPolicy`.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from picking import atomic
from picking.action_space import HEIGHTMAP_SHAPE, Primitive
from picking.perception import object_pixels
from picking.primitives import Action

from .configuration import BerscheidConfig, DiscreteActions
from .model import BerscheidNetworks

POLICY_FORMAT = "picking.berscheid"
REPLAY_FORMAT = "picking.berscheid.replay"
VERSION = 1
PRIMITIVES = (Primitive.GRASP, Primitive.SHIFT)


def _adam(params, lr: float, weight_decay: float) -> torch.optim.Adam:
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)


# ---------------------------------------------------------------------- replay memory
class BerscheidReplay:
    """Ring buffer of (state, primitive, pixel, class, params, reward, done). Heightmaps are stored as
    uint8 colour and float16 height (~24 KB per transition at 60 x 80); no next state is kept, since both
    rewards are final when the transition is added."""

    _ARRAYS = ("rgb", "height", "primitive", "pixel", "cls", "params", "reward", "done")

    def __init__(self, capacity: int, shape: tuple[int, int] = HEIGHTMAP_SHAPE):
        self.capacity = int(capacity)
        self.shape = tuple(int(v) for v in shape)
        h, w = self.shape
        n = self.capacity
        self.rgb = np.zeros((n, 3, h, w), np.uint8)
        self.height = np.zeros((n, h, w), np.float16)
        self.primitive = np.zeros(n, np.int64)
        self.pixel = np.zeros((n, 2), np.int64)
        self.cls = np.zeros(n, np.int64)
        self.params = np.zeros((n, 5), np.float32)
        self.reward = np.zeros(n, np.float32)
        self.done = np.zeros(n, np.bool_)
        self.size = 0
        self.ptr = 0

    def __len__(self) -> int:
        return self.size

    def add(self, heightmap: np.ndarray, primitive: Primitive, row: int, col: int, cls: int,
            params: np.ndarray, reward: float, done: bool) -> int:
        i = self.ptr
        hm = np.asarray(heightmap, dtype=np.float32)
        self.rgb[i] = np.clip(np.round(hm[:3] * 255.0), 0, 255).astype(np.uint8)
        self.height[i] = hm[3].astype(np.float16)
        self.primitive[i] = int(primitive)
        self.pixel[i] = (int(row), int(col))
        self.cls[i] = int(cls)
        p = np.zeros(5, np.float32)
        params = np.asarray(params, dtype=np.float32).ravel()[:5]
        p[: len(params)] = params
        self.params[i] = p
        self.reward[i] = float(reward)
        self.done[i] = bool(done)
        self.ptr = (self.ptr + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def heightmaps(self, idx: np.ndarray) -> np.ndarray:
        """(B, 4, H, W) float32 heightmaps of the slots ``idx``."""
        out = np.empty((len(idx), 4, *self.shape), np.float32)
        out[:, :3] = self.rgb[idx].astype(np.float32) / 255.0
        out[:, 3] = self.height[idx].astype(np.float32)
        return out

    def indices(self, primitive: Primitive) -> np.ndarray:
        return np.flatnonzero(self.primitive[: self.size] == int(primitive))

    def _chronological(self) -> np.ndarray:
        if self.size < self.capacity:
            return np.arange(self.size)
        return (np.arange(self.size) + self.ptr) % self.capacity

    def save(self, path: str | os.PathLike) -> None:
        """A plain ``.npz`` (no pickle), oldest transition first, written to a temp file then renamed."""
        path = Path(path)
        order = self._chronological()
        arrays = {name: getattr(self, name)[order] for name in self._ARRAYS}
        tmp = path.with_name(f"{path.name}.tmp{os.getpid()}")
        with open(tmp, "wb") as f:
            np.savez(f, format=np.array(REPLAY_FORMAT), version=np.array(VERSION),
                     shape=np.array(self.shape, np.int64), **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    def load(self, path: str | os.PathLike) -> None:
        """Replaces the contents with a file of :meth:`save` (the newest ``capacity`` transitions)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                if "format" not in data or str(data["format"]) != REPLAY_FORMAT:
                    raise ValueError(f"{path}: not a {REPLAY_FORMAT} file")
                if tuple(int(v) for v in data["shape"]) != self.shape:
                    raise ValueError(f"{path}: heightmap shape {tuple(data['shape'])} is not {self.shape}")
                arrays = {name: data[name] for name in self._ARRAYS}
        except ValueError as exc:
            message = str(exc)
            raise ValueError(message if message.startswith(f"{path}:") else f"{path}: not a {REPLAY_FORMAT} "
                             f"file ({message})") from exc
        except (OSError, KeyError, EOFError) as exc:
            raise ValueError(f"{path}: cannot read the replay memory ({exc})") from exc
        n = len(arrays["reward"])
        keep = np.arange(max(0, n - self.capacity), n)
        for name in self._ARRAYS:
            getattr(self, name)[: len(keep)] = arrays[name][keep]
        self.size = len(keep)
        self.ptr = self.size % self.capacity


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

    def _exact_ok(self, primitive: Primitive, flat: int, heightmap: np.ndarray) -> bool:
        if self.validator is None:
            return True
        return bool(self.validator.check(self._action(primitive, flat, heightmap.shape[-2:]), heightmap).feasible)

    def _action(self, primitive: Primitive, flat: int, shape, q: float | None = None,
                source: str = "policy") -> Action:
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

    def pick(self, primitive: Primitive, order: np.ndarray, heightmap: np.ndarray, count: int = 1) -> int | None:
        """A feasible flat index from the candidates ``order`` (best first).

        ``count == 1``: the first candidate that passes the batch check and the exact check (the first
        ``exact_checks`` batch-feasible ones are tried). ``count > 1`` (top-k sampling): the first ``count``
        batch-feasible candidates, tried in random order. None when nothing passes the batch check; the
        first batch-feasible one when none passes the exact check (the env then rejects it cheaply).
        """
        tries = max(self.config.exact_checks, 1)
        found = self.feasible_in_order(primitive, order, heightmap, tries if count == 1 else count)
        if not found:
            return None
        if count > 1:
            found = [found[i] for i in torch.randperm(len(found), generator=self.generator).tolist()]
        for flat in found[:tries]:
            if self._exact_ok(primitive, flat, heightmap):
                return flat
        return found[0]

    def random_order(self, primitive: Primitive, mask: np.ndarray | None) -> np.ndarray:
        """All flat candidates in random order, restricted to ``mask`` pixels when it has any."""
        k = self.config.classes(primitive)
        h, w = HEIGHTMAP_SHAPE
        pixels = np.flatnonzero(mask.ravel()) if mask is not None and mask.any() else np.arange(h * w)
        flat = (np.arange(k)[:, None] * (h * w) + pixels[None, :]).ravel()
        perm = torch.randperm(len(flat), generator=self.generator).numpy()
        return flat[perm[: self.config.max_candidates]]

    def decide(self, obs, explore_epsilon: float | None, grasp_only: bool, top_k: int = 1) -> Action:
        """The decision rule; ``explore_epsilon`` None = greedy."""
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
        if flat is None and primitive == Primitive.SHIFT:  # no feasible shift: grasp after all
            primitive, flat = Primitive.GRASP, choose(Primitive.GRASP)
        if flat is None:  # nothing feasible at all: the best-scoring grasp (the env will reject it)
            primitive, flat = Primitive.GRASP, int(order(Primitive.GRASP)[0])
        q = float(scores[primitive].ravel()[flat])
        source = "random" if uniform else "policy"
        self.last_decision = {"primitive": primitive.name.lower(), "best_grasp_q": best_grasp_q,
                              "uniform": bool(uniform), "forced_shift": bool(force_shift)}
        return self._action(primitive, flat, shape, q=q, source=source)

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


# ---------------------------------------------------------------------- learner
class BerscheidLearner(_Scorer):
    """Networks, optimizers, replay memory and update rule of the baseline (see the module docstring)."""

    name = "berscheid"

    def __init__(self, config: BerscheidConfig | None = None, validator=None, seed: int = 0):
        config = config or BerscheidConfig()
        super().__init__(config, validator, seed)
        self.seed = int(seed)
        self.grasp_optimizer = _adam(self.networks.grasp.parameters(), config.lr, config.weight_decay)
        self.shift_optimizer = _adam(self.networks.shift.parameters(), config.lr, config.weight_decay)
        self.replay = BerscheidReplay(config.replay_capacity)
        self.num_updates = 0
        self.num_grasp_updates = 0
        self.num_shift_updates = 0
        self.num_added = 0
        self.last_reward: float | None = None
        self._flip_tables = {
            (fr, fc): {p: torch.as_tensor(self.actions.transform_classes(p, fr, fc)) for p in PRIMITIVES}
            for fr in (False, True) for fc in (False, True)
        }

    # ----- acting and storing
    def epsilon(self, env_step: int) -> float:
        return self.config.epsilon(env_step)

    def act(self, obs, env_step: int = 0, episode_step: int = 0, explore: bool = True,
            grasp_only: bool = False) -> Action:
        """Epsilon-greedy (uniform random feasible action) / top-k while exploring, else greedy.
        ``episode_step`` is not used by this method (the baseline is myopic)."""
        if not explore:
            return self.decide(obs, None, grasp_only)
        return self.decide(obs, self.epsilon(env_step), grasp_only, top_k=max(1, self.config.explore_top_k))

    def add(self, obs, action: Action, reward: float, next_obs, done: bool, info: dict | None = None) -> None:
        """Stores one transition. Grasps keep the env reward (success 0/1); a shift's reward is computed
        here with the grasp network (0 when validation rejected it, since nothing moved)."""
        info = info or {}
        primitive = Primitive(action.primitive)
        cls = self.actions.class_of(primitive, action.params)
        if primitive == Primitive.GRASP:
            r = float(reward)
        elif info.get("feasible", True) is False:
            r = 0.0
        else:
            r = self.shift_reward(obs.heightmap, next_obs.heightmap, action.row, action.col)
        self.replay.add(obs.heightmap, primitive, action.row, action.col, cls, action.params, r, done)
        self.num_added += 1
        self.last_reward = r

    def add_transition(self, transition: dict) -> None:
        """The training loop's form of :meth:`add` (a dict of arrays, see picking/training.py)."""
        from types import SimpleNamespace

        action = Action(Primitive(transition["primitive"]), int(transition["pixel"][0]), int(transition["pixel"][1]),
                        np.asarray(transition["params"]))
        self.add(SimpleNamespace(heightmap=transition["heightmap"]), action, transition["reward"],
                 SimpleNamespace(heightmap=transition["next_heightmap"]), transition["done"],
                 {"feasible": transition.get("feasible", True)})

    # ----- learning
    def _sample(self, primitive: Primitive) -> np.ndarray | None:
        cfg = self.config
        idx = self.replay.indices(primitive)
        need = cfg.min_grasps if primitive == Primitive.GRASP else cfg.min_shifts
        if len(idx) < max(need, 1):
            return None
        b = cfg.batch_size
        reward = self.replay.reward[idx]
        positive = reward > 0.5 if primitive == Primitive.GRASP else reward > 0.0
        pos, neg = idx[positive], idx[~positive]
        draw = lambda pool, n: pool[torch.randint(len(pool), (n,), generator=self.generator).numpy()]
        if cfg.balanced_sampling and len(pos) and len(neg):
            half = b // 2
            return np.concatenate([draw(pos, half), draw(neg, b - half)])
        return draw(idx, b)

    def _batch(self, idx: np.ndarray, primitive: Primitive):
        x = torch.as_tensor(self.replay.heightmaps(idx))
        pixel = torch.as_tensor(self.replay.pixel[idx]).clone()
        cls = torch.as_tensor(self.replay.cls[idx]).clone()
        if self.config.flip_augmentation:
            h, w = x.shape[-2:]
            flips = torch.randint(2, (len(idx), 2), generator=self.generator).bool()
            for i, (fr, fc) in enumerate(flips.tolist()):
                dims = [d for d, f in ((1, fr), (2, fc)) if f]
                if dims:
                    x[i] = torch.flip(x[i], dims)
                if fr:
                    pixel[i, 0] = h - 1 - pixel[i, 0]
                if fc:
                    pixel[i, 1] = w - 1 - pixel[i, 1]
                cls[i] = self._flip_tables[(fr, fc)][primitive][cls[i]]
        x = x.to(self.device)
        if self.config.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        target = torch.as_tensor(self.replay.reward[idx]).to(self.device)
        return x, pixel.to(self.device), cls.to(self.device), target

    def _step(self, primitive: Primitive, idx: np.ndarray) -> dict[str, float]:
        net = self.networks.grasp if primitive == Primitive.GRASP else self.networks.shift
        optimizer = self.grasp_optimizer if primitive == Primitive.GRASP else self.shift_optimizer
        x, pixel, cls, target = self._batch(idx, primitive)
        net.train()
        optimizer.zero_grad(set_to_none=True)
        with self._autocast():
            out = net(x)  # (B, K, H, W)
        b = torch.arange(out.shape[0], device=out.device)
        raw = out[b, cls, pixel[:, 0], pixel[:, 1]].float()
        name = "grasp" if primitive == Primitive.GRASP else "shift"
        metrics: dict[str, float] = {}
        if primitive == Primitive.GRASP:
            loss = F.binary_cross_entropy_with_logits(raw, target)
            prob = torch.sigmoid(raw.detach())
            metrics[f"{name}/accuracy"] = float(((prob > 0.5) == (target > 0.5)).float().mean())
            metrics[f"{name}/prediction"] = float(prob.mean())
        else:
            value = torch.tanh(raw)
            loss = F.mse_loss(value, target)
            metrics[f"{name}/prediction"] = float(value.detach().mean())
        loss.backward()
        optimizer.step()
        metrics[f"{name}/loss"] = float(loss.detach())
        metrics[f"{name}/target"] = float(target.mean())
        return metrics

    def update(self) -> dict[str, float]:
        """One gradient step of the grasp network (and of the shift network once it has data). Returns
        {} until ``min_grasps`` grasp transitions are stored."""
        grasp_idx = self._sample(Primitive.GRASP)
        if grasp_idx is None:
            return {}
        metrics = self._step(Primitive.GRASP, grasp_idx)
        self.num_grasp_updates += 1
        shift_idx = self._sample(Primitive.SHIFT)
        if shift_idx is not None:
            metrics.update(self._step(Primitive.SHIFT, shift_idx))
            self.num_shift_updates += 1
        self.num_updates += 1
        metrics["num_updates"] = float(self.num_updates)
        metrics["replay/size"] = float(len(self.replay))
        return metrics

    # ----- weights for env workers (picking/training.py)
    def actor_weights(self) -> dict:
        return {k: v.detach().cpu().clone() for k, v in self.networks.state_dict().items()}

    def load_actor_weights(self, weights: dict) -> None:
        self.networks.load_state_dict(weights)

    # ----- state
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimizers, counters and RNG state; tensors and plain values only."""
        return {
            "config": self.config.to_dict(),
            "seed": self.seed,
            "networks": self.networks.state_dict(),
            "grasp_optimizer": self.grasp_optimizer.state_dict(),
            "shift_optimizer": self.shift_optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "num_updates": int(self.num_updates),
            "num_grasp_updates": int(self.num_grasp_updates),
            "num_shift_updates": int(self.num_shift_updates),
            "num_added": int(self.num_added),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.networks.load_state_dict(state["networks"])
        self.grasp_optimizer.load_state_dict(state["grasp_optimizer"])
        self.shift_optimizer.load_state_dict(state["shift_optimizer"])
        self.generator.set_state(state["generator"])
        self.num_updates = int(state["num_updates"])
        self.num_grasp_updates = int(state.get("num_grasp_updates", 0))
        self.num_shift_updates = int(state.get("num_shift_updates", 0))
        self.num_added = int(state.get("num_added", 0))

    def save_replay(self, path: str | os.PathLike) -> None:
        self.replay.save(path)

    def load_replay(self, path: str | os.PathLike) -> None:
        self.replay.load(path)

    def export_policy(self, path: str | os.PathLike, metadata: dict[str, Any] | None = None) -> None:
        """The networks for inference, atomically: {"format", "version", "config", "networks", "metadata"}."""
        atomic.torch_save({
            "format": POLICY_FORMAT,
            "version": VERSION,
            "config": self.config.to_dict(),
            "networks": {"grasp": self.networks.grasp.state_dict(), "shift": self.networks.shift.state_dict()},
            "metadata": {"num_updates": int(self.num_updates), "num_added": int(self.num_added),
                         "seed": self.seed, **dict(metadata or {})},
        }, path)


# ---------------------------------------------------------------------- greedy policy
class BerscheidPolicy:
    """Greedy Berscheid policy from an exported checkpoint dict (see :meth:`BerscheidLearner.export_policy`)."""

    name = "berscheid"

    def __init__(self, validator, checkpoint: dict[str, Any], seed: int = 0):
        if not isinstance(checkpoint, dict) or checkpoint.get("format") != POLICY_FORMAT:
            found = checkpoint.get("format") if isinstance(checkpoint, dict) else type(checkpoint).__name__
            raise ValueError(f"not a {POLICY_FORMAT} checkpoint (format {found!r})")
        if int(checkpoint.get("version", -1)) > VERSION:
            raise ValueError(f"{POLICY_FORMAT} version {checkpoint.get('version')}; this code reads up to {VERSION}")
        try:
            config = BerscheidConfig.from_dict({**checkpoint["config"], "device": "cpu"})
            self._scorer = _Scorer(config, validator, seed)
            nets = checkpoint["networks"]
            self._scorer.networks.grasp.load_state_dict(nets["grasp"])
            self._scorer.networks.shift.load_state_dict(nets["shift"])
        except (KeyError, TypeError, RuntimeError) as exc:
            raise ValueError(f"{POLICY_FORMAT} checkpoint does not fit this code: {exc}") from exc
        self._scorer.networks.eval()
        self.config = config
        self.metadata = dict(checkpoint.get("metadata", {}))

    @property
    def last_q_maps(self) -> dict[Primitive, np.ndarray]:
        return self._scorer.last_q_maps

    @property
    def networks(self) -> BerscheidNetworks:
        return self._scorer.networks

    def reset(self, seed: int) -> None:
        self._scorer.generator.manual_seed(int(seed))

    def act(self, obs, step: int = 0, grasp_only: bool = False) -> Action:
        return self._scorer.decide(obs, None, grasp_only)


def load_berscheid_policy(path: str | os.PathLike, validator, seed: int = 0) -> BerscheidPolicy:
    """A :class:`BerscheidPolicy` from a file of :meth:`BerscheidLearner.export_policy`; ValueError naming
    the file when it is not one (a one-line PolicyFileError from the one reader of every policy file,
    picking/policies/loading.py; FileNotFoundError when there is no file)."""
    from picking.policies.loading import building, read_checkpoint

    data = read_checkpoint(path, POLICY_FORMAT, required=("config", "networks"), max_version=VERSION)
    with building(path, POLICY_FORMAT):
        return BerscheidPolicy(validator, data, seed)
