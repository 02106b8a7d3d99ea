"""The networks' outputs for the heightmap being decided, kept while the heightmap stays the same (ours).

The env refuses an action that fails its check and nothing in the bin moves, so the next decision sees the
very same heightmap: 31 of 90 networks-only decisions close to the walls and 19 of 52 on the randomized bin
(seeds 1000-1005, `docs/decisions.md`). The greedy networks draw nothing at random, so their maps and Phi_1's
embedding there are the numbers they gave the decision before: kept, not run again. A heightmap that differs
in any value (a real camera's noise, an object that moved) runs them anew."""

from __future__ import annotations

import numpy as np

from picking.action_space import Primitive


class SceneNetworks:
    """``maps`` and ``phi1_embedding`` of one agent for the latest heightmap, computed once per heightmap."""

    def __init__(self, agent):
        self.agent = agent
        self.clear()

    def clear(self) -> None:
        self._heightmap: np.ndarray | None = None
        self._maps: dict = {}  # {(t, pixels or None): predict_maps' output}
        self._phi1 = None

    def _scene(self, heightmap: np.ndarray) -> None:
        if self._heightmap is None or not np.array_equal(self._heightmap, heightmap):
            self.clear()
            self._heightmap = np.array(heightmap, copy=True)

    def maps(self, heightmap: np.ndarray, t: int, pixels: np.ndarray | None = None,
             embeddings: dict | None = None) -> dict:
        """``agent.predict_maps(heightmap, t=t, keep_embedding=True, pixels=pixels, embeddings=embeddings)``
        (``embeddings`` from an earlier call on this heightmap). Callers read the tensors, never write them."""
        self._scene(heightmap)
        key = (t, None if pixels is None else np.asarray(pixels, np.int64).tobytes())
        if key not in self._maps:
            if embeddings is None:  # the encoders of an earlier call at the same step network, if any
                embeddings = next(({p: m["embedding"] for p, m in maps.items()}
                                   for (t_, _), maps in self._maps.items() if t_ == t), None)
            self._maps[key] = self.agent.predict_maps(heightmap, t=t, keep_embedding=True, pixels=pixels,
                                                      embeddings=embeddings)
        return self._maps[key]

    def phi1_embedding(self, heightmap: np.ndarray):
        """Phi_1's grasp embedding (the last step network's grasp encoder) of ``heightmap``."""
        self._scene(heightmap)
        if self._phi1 is None:
            self._phi1 = self.agent.embedding(heightmap, Primitive.GRASP, self.agent.horizon - 1)
        return self._phi1
