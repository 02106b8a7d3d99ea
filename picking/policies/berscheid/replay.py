"""The Berscheid baseline's replay memory (atomic saves, resumable)."""

from __future__ import annotations

import os

import numpy as np

from picking import atomic
from picking.action_space import HEIGHTMAP_SHAPE, Primitive

REPLAY_FORMAT = "picking.berscheid.replay"
REPLAY_VERSION = 1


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
        """A plain ``.npz`` (no pickle), oldest transition first, written atomically."""
        order = self._chronological()
        arrays = {name: getattr(self, name)[order] for name in self._ARRAYS}
        atomic.savez(path, format=np.array(REPLAY_FORMAT), version=np.array(REPLAY_VERSION),
                     shape=np.array(self.shape, np.int64), **arrays)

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
