"""Replay memory of hybrid-SAC transitions, with the paper's balanced mini-batch sampling.

A transition is (s_t, primitive, pixel, normalized params, r_t, s_{t+1}, done, t, next feasibility masks),
plus its episode number, for a shift whether it moved the objects (``effective``, ours: the shift
critics' balanced batches need a success that exists; a shift's reward is always 0), and whether the
heuristic chose it (``demo``, for the optional behaviour-cloning term).
Heightmaps are stored compactly: colour as uint8 (0..255), height as float16 (m; ~0.06 mm resolution at
10 cm), so a 60x80 transition costs ~48 KB. Parameters are padded to the longest primitive (5 values,
zeros after a grasp's 3). ``save``/``load`` use a plain ``.npz`` (no pickle) written atomically.
"""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np

from picking import atomic
from picking.action_space import ACTION_DIMS, HEIGHTMAP_SHAPE, Primitive

MAX_ACTION_DIM = max(ACTION_DIMS.values())
FORMAT = "picking.hybrid_sac.replay"
VERSION = 1
_ARRAYS = ("rgb", "height", "next_rgb", "next_height", "next_mask", "primitive", "pixel", "params", "reward", "done", "step",
           "episode", "effective", "demo")
_OPTIONAL = {"episode": -1, "effective": False, "demo": False}  # absent in files written before they existed


def as_chw(heightmap: np.ndarray, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A heightmap as float32 (4, H, W); accepts (4, H, W) or (H, W, 4)."""
    x = np.asarray(heightmap, dtype=np.float32)
    if x.ndim != 3:
        raise ValueError(f"heightmap must be 3-D (4,H,W) or (H,W,4), got shape {x.shape}")
    if x.shape[0] != 4 and x.shape[-1] == 4:
        x = np.moveaxis(x, -1, 0)
    if x.shape[0] != 4 or (shape is not None and tuple(x.shape[1:]) != tuple(shape)):
        raise ValueError(f"heightmap shape {x.shape} is not (4, {shape}) or its (H, W, 4) transpose")
    return x


class ReplayMemory:
    """Ring buffer of transitions; ``sample`` returns float32 numpy mini-batches for :meth:`HybridSAC.update`."""

    def __init__(self, capacity: int = 10000, heightmap_shape: tuple[int, int] = HEIGHTMAP_SHAPE, seed: int | None = 0):
        self.capacity = int(capacity)
        self.shape = tuple(int(v) for v in heightmap_shape)
        self.rng = np.random.default_rng(seed)
        self.size = 0
        self.ptr = 0
        h, w = self.shape
        n = self.capacity
        self.rgb = np.zeros((n, 3, h, w), np.uint8)
        self.height = np.zeros((n, h, w), np.float16)
        self.next_rgb = np.zeros((n, 3, h, w), np.uint8)
        self.next_height = np.zeros((n, h, w), np.float16)
        self.next_mask = np.ones((n, 2, h, w), np.bool_)
        self.primitive = np.zeros(n, np.int64)
        self.pixel = np.zeros((n, 2), np.int64)
        self.params = np.zeros((n, MAX_ACTION_DIM), np.float32)
        self.reward = np.zeros(n, np.float32)
        self.done = np.zeros(n, np.bool_)
        self.step = np.zeros(n, np.int64)
        self.episode = np.full(n, -1, np.int64)
        self.effective = np.zeros(n, np.bool_)
        self.demo = np.zeros(n, np.bool_)

    def __len__(self) -> int:
        return self.size

    @property
    def num_successes(self) -> int:
        return int((self.reward[: self.size] > 0.5).sum())

    def add(
        self,
        heightmap: np.ndarray,
        primitive: Primitive | int,
        pixel: tuple[int, int],
        params: np.ndarray,
        reward: float,
        next_heightmap: np.ndarray,
        done: bool,
        step: int,
        next_masks: np.ndarray | None = None,
        episode: int = -1,
        effective: bool = False,
        demo: bool = False,
    ) -> int:
        """Stores one transition; returns its slot. ``params`` are normalized, length |a^primitive|.

        ``next_masks`` (2, H, W) bool, indexed by primitive, marks feasible pixels of s_{t+1} for the
        bootstrap max; None means every pixel counts as feasible.
        """
        primitive = Primitive(int(primitive))
        params = np.asarray(params, dtype=np.float32).reshape(-1)
        if params.shape[0] != ACTION_DIMS[primitive]:
            raise ValueError(f"{primitive.name} takes {ACTION_DIMS[primitive]} params, got {params.shape[0]}")
        row, col = int(pixel[0]), int(pixel[1])
        if not (0 <= row < self.shape[0] and 0 <= col < self.shape[1]):
            raise ValueError(f"pixel {(row, col)} outside the {self.shape} grid")
        i = self.ptr
        s, s2 = as_chw(heightmap, self.shape), as_chw(next_heightmap, self.shape)
        self.rgb[i] = np.round(np.clip(s[:3], 0.0, 1.0) * 255.0).astype(np.uint8)
        self.height[i] = s[3].astype(np.float16)
        self.next_rgb[i] = np.round(np.clip(s2[:3], 0.0, 1.0) * 255.0).astype(np.uint8)
        self.next_height[i] = s2[3].astype(np.float16)
        self.next_mask[i] = True if next_masks is None else np.asarray(next_masks, dtype=bool).reshape(2, *self.shape)
        self.primitive[i] = int(primitive)
        self.pixel[i] = (row, col)
        self.params[i] = 0.0
        self.params[i, : params.shape[0]] = params
        self.reward[i] = float(reward)
        self.done[i] = bool(done)
        self.step[i] = int(step)
        self.episode[i] = int(episode)
        self.effective[i] = bool(effective)
        self.demo[i] = bool(demo)
        self.ptr = (self.ptr + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def sample_indices(self, batch_size: int, balanced: bool = True, rng: np.random.Generator | None = None,
                       shift_share: float | None = None) -> np.ndarray:
        """Indices of a mini-batch.

        balanced (paper): batch_size//2 successes (reward > 0.5), the rest failures, when both kinds exist
        (each group drawn without replacement when large enough), else uniform. With ``shift_share`` (ours)
        each primitive gets its own balanced share: round(shift_share * batch_size) shifts, half of them
        effective (they moved the objects), and the rest grasps, half of them successful.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay memory")
        rng = self.rng if rng is None else rng
        if balanced and shift_share is not None:
            grasp = self.primitive[: self.size] == int(Primitive.GRASP)
            good = np.where(grasp, self.reward[: self.size] > 0.5, self.effective[: self.size])
            n_shift = int(round(shift_share * batch_size)) if (~grasp).any() and grasp.any() else 0
            if not grasp.any():
                n_shift = batch_size
            parts = []
            for kind, n in ((grasp, batch_size - n_shift), (~grasp, n_shift)):
                if n == 0:
                    continue
                yes, no = np.flatnonzero(kind & good), np.flatnonzero(kind & ~good)
                if len(yes) and len(no):
                    n_yes = n // 2
                    parts += [rng.choice(yes, n_yes, replace=len(yes) < n_yes),
                              rng.choice(no, n - n_yes, replace=len(no) < n - n_yes)]
                else:
                    pool = yes if len(yes) else no
                    parts.append(rng.choice(pool, n, replace=len(pool) < n))
            return rng.permutation(np.concatenate(parts))
        if balanced:
            success = np.flatnonzero(self.reward[: self.size] > 0.5)
            failure = np.flatnonzero(self.reward[: self.size] <= 0.5)
            if len(success) and len(failure):
                n_s = batch_size // 2
                n_f = batch_size - n_s
                idx = np.concatenate(
                    [
                        rng.choice(success, n_s, replace=len(success) < n_s),
                        rng.choice(failure, n_f, replace=len(failure) < n_f),
                    ]
                )
                return rng.permutation(idx)
        return rng.choice(self.size, batch_size, replace=self.size < batch_size)

    def grasp_success_rate(self) -> float | None:
        """Share of the stored grasps that held something (the prior of a balanced BCE critic), or None."""
        grasp = self.primitive[: self.size] == int(Primitive.GRASP)
        return float((self.reward[: self.size][grasp] > 0.5).mean()) if grasp.any() else None

    def heightmaps(self, indices: np.ndarray, next_state: bool = False) -> np.ndarray:
        """float32 heightmaps (B, 4, H, W) (RGB in [0, 1], height in m) of s_t, or of s_{t+1}, at ``indices``."""
        idx = np.asarray(indices)
        rgb, height = (self.next_rgb, self.next_height) if next_state else (self.rgb, self.height)
        return np.concatenate([rgb[idx].astype(np.float32) / 255.0, height[idx, None].astype(np.float32)], axis=1)

    def batch(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The transitions at ``indices`` as float32 heightmaps (B, 4, H, W) and friends."""
        idx = np.asarray(indices)
        return {
            "heightmap": self.heightmaps(idx),
            "next_heightmap": self.heightmaps(idx, next_state=True),
            "next_mask": self.next_mask[idx].copy(),
            "primitive": self.primitive[idx].copy(),
            "pixel": self.pixel[idx].copy(),
            "params": self.params[idx].copy(),
            "reward": self.reward[idx].copy(),
            "done": self.done[idx].copy(),
            "step": self.step[idx].copy(),
            "effective": self.effective[idx].copy(),
            "demo": self.demo[idx].copy(),
        }

    def sample(self, batch_size: int, balanced: bool = True, rng: np.random.Generator | None = None,
               shift_share: float | None = None) -> dict[str, np.ndarray]:
        """A mini-batch (see :meth:`batch`), balanced as in :meth:`sample_indices`, with the memory's grasp
        success rate as ``grasp_prior``."""
        batch = self.batch(self.sample_indices(batch_size, balanced, rng, shift_share))
        prior = self.grasp_success_rate()
        batch["grasp_prior"] = np.float32(np.nan if prior is None else prior)
        return batch

    @staticmethod
    def merge_batches(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """One mini-batch from several (:meth:`sample` of different memories), row blocks in order; the
        grasp prior is their prior weighted by their rows (the memories' own rates where they have one)."""
        if len(parts) == 1:
            return parts[0]
        out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "grasp_prior"}
        weights = [(len(p["reward"]), float(p["grasp_prior"])) for p in parts if np.isfinite(p["grasp_prior"])]
        total = sum(n for n, _ in weights)
        out["grasp_prior"] = np.float32(sum(n * v for n, v in weights) / total if total else np.nan)
        return out

    @classmethod
    def concatenate(cls, memories: list[ReplayMemory]) -> ReplayMemory:
        """One memory holding the transitions of ``memories``, one after the other (each one's slots in their
        stored order), episodes renumbered so that they stay apart: e.g. two collected datasets for one offline
        fit (``benchmarks/critic_fit.py --extra-replay``)."""
        shapes = {m.shape for m in memories}
        if len(shapes) != 1:
            raise ValueError(f"memories of different heightmap shapes {sorted(shapes)} cannot be concatenated")
        out = cls(sum(len(m) for m in memories), memories[0].shape, seed=None)
        start, episodes = 0, 0
        for m in memories:
            n = len(m)
            for name in _ARRAYS:
                getattr(out, name)[start:start + n] = getattr(m, name)[:n]
            own = m.episode[:n]
            out.episode[start:start + n] = np.where(own >= 0, own + episodes, -1)
            episodes += int(own.max()) + 1 if n and (own >= 0).any() else 0
            start += n
        out.size, out.ptr = start, 0
        return out

    # ----- persistence -----
    def save(self, path: str | os.PathLike) -> None:
        """Writes ``path`` (npz, no pickle) atomically (:func:`picking.atomic.savez`).

        Slots are stored as they are (with the write pointer and the sampling RNG's state), so a memory
        loaded with the same capacity samples exactly as this one would.
        """
        arrays = {name: getattr(self, name)[: self.size] for name in _ARRAYS}
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "capacity": self.capacity,
            "ptr": self.ptr,
            "shape": list(self.shape),
            "rng_state": self.rng.bit_generator.state,
        }
        atomic.savez(path, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, capacity: int | None = None) -> ReplayMemory:
        """Reads a file written by :meth:`save`; ``capacity`` may grow the buffer (keeps the newest if smaller)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                n = len(data["reward"])
                arrays = {name: data[name] if name in data else np.full(n, _OPTIONAL[name])
                          for name in _ARRAYS}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:  # missing, truncated, not npz
            raise ValueError(f"{path} is not a readable hybrid SAC replay memory ({type(exc).__name__}: "
                             f"{' '.join(str(exc).split())[:200]})") from exc
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path} is not a hybrid SAC replay memory (format {meta.get('format')!r})")
        saved_capacity = int(meta["capacity"])
        memory = cls(capacity or saved_capacity, tuple(meta["shape"]), seed=None)
        memory.rng.bit_generator.state = meta["rng_state"]
        n = len(arrays["reward"])
        if memory.capacity == saved_capacity:  # same layout: slots and write pointer as saved
            order, memory.ptr = np.arange(n), int(meta["ptr"])
        else:  # oldest first, keeping the newest transitions that fit
            order = (np.arange(n) + int(meta["ptr"])) % n if n == saved_capacity else np.arange(n)
            order = order[max(0, n - memory.capacity) :]
            memory.ptr = len(order) % memory.capacity
        for name in _ARRAYS:
            getattr(memory, name)[: len(order)] = arrays[name][order]
        memory.size = len(order)
        return memory
