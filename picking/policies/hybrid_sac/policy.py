"""The hybrid SAC policy acting in the environment: Q-maps and action maps from the networks, infeasible
pixels masked by the validator's batch check, then the best primitive and pixel (paper, Inference).

Only the highest-Q pixels are checked (``candidates`` per primitive): the argmax over feasible pixels is
the same as masking the whole map, at a fraction of the cost. With ``act_on_objects`` (ours) pixels of
the change-detection mask are ranked before the rest: the critic is trained only at executed pixels,
nearly all of them on objects, so its values over bare floor are extrapolation.

Where the networks run (ours): the Pixel Encoder once per primitive on the whole heightmap; the actor and
critic heads, which cost more than the encoder at every pixel, only where a ranking can reach. The critic
search (``critic_search``) takes the SEARCH_PIXELS best-ranked untried pixels per primitive, preferred ones
first, so with ``act_on_objects`` the heads run at the preferred pixels only (the grown object mask, 700-830
of the 4,800 at the start of a randomized episode). When a ranking goes past them (fewer untried, spaced
preferred pixels than SEARCH_PIXELS), when nothing is preferred, and for the feasibility masks of the
fallback, they run at every pixel on the same encoder output. The choice is the same as with whole maps
(``tests/test_hybrid_sac.py`` checks it). ``HybridSACPolicy.full_maps`` runs them at every pixel on every
decision, for viewers of the Q-maps (``picking-cli run`` sets it when it records); without it
``last_q_maps`` is NaN where the heads did not run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from picking import action_space as A
from picking.action_space import Primitive
from picking.perception import object_pixels
from picking.primitives import SHIFT_MOVED_CELLS, Action

from .algorithm import HybridSAC
from .configuration import HybridSACConfig
from .files import load_policy
from .model import ROW_BUCKET, encode_actions

CANDIDATES = 48  # top-Q pixels per primitive given to the batch feasibility check
EXACT_CHECKS = 24  # best batch-feasible candidates given to the exact check, in order of Q
SEARCH_PIXELS = 8  # distinct best-ranked pixels per primitive for the critic and orientation searches
SEARCH_EXACT_CHECKS = 16  # exact checks per primitive in the critic search
SEARCH_SPACING = 3  # cells (L1) between the pixels of one search
UNCHANGED_M = 0.002  # m: a heightmap that moved less than this everywhere is the same scene
REPEAT_CELLS = 2  # cells (L1) around an action already tried in the same scene that are skipped
TABU_WINDOW = 4  # cells around a tried action's pixel where a change of the scene lifts its tabu
TABU_CHANGE_M = 0.01  # m of height change that counts as a change there (above the camera's noise)
TABU_CHANGED_CELLS = 3  # cells of the window that must change
HELD_CELLS = 10  # object cells a grasp must take out of the mask to count as holding (heuristic_after_failures)
# failed_pose_memory: how close a candidate must be to a failed action to count as the same pose
FAILED_POSE_CELLS = 6.0  # pixel distance (3 cm): a failed grasp nudges its object by 1-2 cm
FAILED_AXIS_DEG = 20.0  # grasps: the closing axes' angle (the hand's half turn is the same axis)
FAILED_TILT = 0.2  # grasps: |sin(pitch) (cos yaw, sin yaw)| apart, ~11 deg of pitch at one yaw
FAILED_PUSH_DEG = 30.0  # shifts: the push directions' angle


def preferred_pixels(agent: HybridSAC, observation) -> np.ndarray | None:
    """Pixels ranked before all others (the grown object mask), or None to rank by Q alone."""
    if not agent.config.act_on_objects:
        return None
    return object_pixels(getattr(observation, "mask", None), agent.config.object_margin_cells)


def _ranking(q: np.ndarray, preferred: np.ndarray | None) -> np.ndarray:
    """Flat pixel indices, preferred pixels first, each group by descending Q."""
    if preferred is None:
        return np.argsort(-q.ravel(), kind="stable")
    return np.lexsort((-q.ravel(), ~preferred.ravel()))


def feasibility_masks(agent: HybridSAC, validator, heightmap: np.ndarray, t: int,
                      grasp_only: bool = False, candidates: int = CANDIDATES,
                      preferred: np.ndarray | None = None, maps: dict | None = None) -> tuple[dict, dict]:
    """Greedy maps of step network ``t`` and {Primitive: (H, W) bool} masks: True where one of the
    ``candidates`` best-ranked pixels (``preferred`` ones first, then by Q) passes the batch check with
    its own parameters (everything else False)."""
    maps = agent.predict_maps(heightmap, t=t) if maps is None else maps
    masks = {}
    for p in (Primitive.GRASP, Primitive.SHIFT):
        q = maps[p]["q"][0].numpy()
        mask = np.zeros(q.shape, bool)
        if not (grasp_only and p == Primitive.SHIFT):
            flat = _ranking(q, preferred)[:candidates]
            pixels = np.stack(np.unravel_index(flat, q.shape), 1)
            params = maps[p]["action"][0].numpy()[:, pixels[:, 0], pixels[:, 1]].T
            ok = validator.batch_feasible(p, params, heightmap, pixels)
            mask[pixels[ok, 0], pixels[ok, 1]] = True
        masks[p] = mask
    return maps, masks


class HybridSACPolicy:
    """``act(observation, step, grasp_only)`` for evaluation and bin sessions (greedy)."""

    name = "hybrid_sac"

    def __init__(self, agent: HybridSAC, validator, seed: int = 0, step_network: int = 0, full_maps: bool = False):
        self.agent = agent
        self.validator = validator
        self.step_network = step_network  # receding horizon: always one step of look-ahead (Phi_0)
        self.full_maps = full_maps  # heads at every pixel every time (whole Q-maps for a viewer); same choices
        self.last_q_maps: dict[Primitive, np.ndarray] = {}
        self.heuristic = None
        wanted = agent.config.heuristic_candidates or agent.config.heuristic_after_failures or agent.config.heuristic_when_stuck
        if wanted and validator is not None:
            from picking.policies.heuristic import HeuristicPolicy

            self.heuristic = HeuristicPolicy(validator, seed=seed)
        self.reset(seed)

    @classmethod
    def from_checkpoint(cls, checkpoint: dict[str, Any], validator, seed: int = 0) -> HybridSACPolicy:
        config = HybridSACConfig.from_dict({**checkpoint["config"], "use_bf16": None, "device": "cpu"})
        agent = HybridSAC(config)
        agent.networks.load_state_dict(checkpoint["networks"])
        agent.networks.eval()
        return cls(agent, validator, seed)

    @classmethod
    def from_file(cls, path, validator, seed: int = 0) -> HybridSACPolicy:
        return cls(load_policy(path), validator, seed)

    def warm_up(self, max_pixels: int = 1024) -> None:
        """Runs the heads at every row count a decision pads to (``model.ROW_BUCKET``) up to ``max_pixels``
        candidate pixels, and once at every pixel, on a blank heightmap: oneDNN builds a kernel the first
        time it meets a matrix shape (~9 ms each, measured), which would otherwise fall on the first
        decisions of a session. Changes no state a decision reads."""
        heightmap = np.zeros((4, *A.HEIGHTMAP_SHAPE), np.float32)
        pixels = np.argwhere(np.ones(A.HEIGHTMAP_SHAPE, bool))
        with torch.random.fork_rng(devices=[]):
            maps = self.agent.predict_maps(heightmap, t=0, keep_embedding=True)
            embeddings = {p: m["embedding"] for p, m in maps.items()}
            for n in range(ROW_BUCKET, max_pixels + 1, ROW_BUCKET):
                self.agent.predict_maps(heightmap, t=0, pixels=pixels[:n], embeddings=embeddings)

    def reset(self, seed: int) -> None:
        self.agent.act_generator.manual_seed(int(seed))
        self.rng = np.random.default_rng(int(seed))  # breaks ties between equal critic values
        self._tried: list[tuple[Primitive, int, int]] = []
        self._tried_height: list[np.ndarray] = []  # the height channel when each was tried (tabu)
        self._last_height: np.ndarray | None = None
        self.failures_in_a_row = 0  # as the mask shows them (heuristic_after_failures)
        self._previous: tuple[Action, np.ndarray] | None = None  # the last action and the mask it was chosen on
        self._failed: list[Action] = []  # this episode's actions that achieved nothing (failed_pose_memory)
        self._deferred = False  # the last decision shifted while the floor deferred grasps (grasp_success_floor)
        if self.heuristic is not None:
            self.heuristic.reset(seed)

    def _note_scene(self, heightmap: np.ndarray) -> None:
        """Forgets tried actions once the scene changed: a greedy policy would otherwise repeat an action
        that achieved nothing until the episode ends.

        With ``tabu`` (ours) per action, where the scene changed near its pixel: the sensor's noise and a
        change elsewhere (another object grasped) keep it tabu, as the paper's change detection would not
        see a reason to try it again. Without, the whole heightmap decides (any change over 2 mm)."""
        height = heightmap[3]
        if self.agent.config.tabu:
            keep = [k for k, ((_, r, c), before) in enumerate(zip(self._tried, self._tried_height))
                    if not self._changed_near(before, height, r, c)]
            self._tried = [self._tried[k] for k in keep]
            self._tried_height = [self._tried_height[k] for k in keep]
        elif self._last_height is None or np.abs(height - self._last_height).max() > UNCHANGED_M:
            self._tried, self._tried_height = [], []
        self._last_height = height.copy()

    @staticmethod
    def _changed_near(before: np.ndarray, after: np.ndarray, row: int, col: int) -> bool:
        w = TABU_WINDOW
        window = (slice(max(row - w, 0), row + w + 1), slice(max(col - w, 0), col + w + 1))
        return int((np.abs(after[window] - before[window]) > TABU_CHANGE_M).sum()) >= TABU_CHANGED_CELLS

    def _was_tried(self, primitive: Primitive, row: int, col: int) -> bool:
        return any(primitive == p and abs(row - r) + abs(col - c) <= REPEAT_CELLS for p, r, c in self._tried)

    def _untried(self, ranked: list) -> list:
        """Drops candidates next to actions already tried in this very scene."""
        fresh = [c for c in ranked if not self._was_tried(c[1], c[2], c[3])]
        return fresh or ranked

    def _remember(self, action: Action) -> Action:
        self._tried.append((action.primitive, action.row, action.col))
        self._tried_height.append(self._last_height)
        return action

    def act(self, observation, step: int = 0, grasp_only: bool = False) -> Action:
        mask = getattr(observation, "mask", None)
        if self._previous is not None and mask is not None:
            previous, before = self._previous
            if previous.primitive == Primitive.GRASP:
                worked = int(before.sum()) - int(mask.sum()) >= HELD_CELLS
            else:
                worked = int(np.count_nonzero(mask != before)) >= SHIFT_MOVED_CELLS
            self.failures_in_a_row = 0 if worked else self.failures_in_a_row + 1
            if not worked:
                self._failed.append(previous)
        n = self.agent.config.heuristic_after_failures
        if n and self.heuristic is not None and self.failures_in_a_row >= n and (self.failures_in_a_row - n) % 2 == 0:
            action = self.heuristic.act(observation, step, grasp_only)  # the policy and it take turns from here
            action.why = f"{self.failures_in_a_row} failed actions in a row"
        else:
            action = self._decide(observation, grasp_only)
        self._previous = (action, mask.copy()) if mask is not None else None
        return action

    def _like_failed(self, primitive: Primitive, params: np.ndarray, where: np.ndarray) -> np.ndarray:
        """(N,) bool: candidates (normalized ``params`` (N, |a|) at pixels ``where`` (N, 2)) in the same pose as
        an action of this episode that achieved nothing (``failed_pose_memory``).

        The critic's belief about a pose on an object does not change when the pose fails, and each failed
        grasp nudges its object, which lifts the tabu: without this, one wrong belief about the last object
        of a bin was tried until the episode's failure limit (README, "Why completion is short")."""
        failed = [a for a in self._failed if a.primitive == primitive]
        similar = np.zeros(len(params), bool)
        if not failed or not self.agent.config.failed_pose_memory or not len(params):
            return similar
        pose, pose_f = _pose_vectors(primitive, params), _pose_vectors(primitive, np.array([a.params for a in failed]))
        where = np.asarray(where, np.float64)
        for a, f in zip(failed, pose_f):
            near = np.hypot(where[:, 0] - a.row, where[:, 1] - a.col) <= FAILED_POSE_CELLS
            if primitive == Primitive.GRASP:
                axis = pose[:, :2] @ f[:2] >= np.cos(np.radians(2 * FAILED_AXIS_DEG))  # doubled angles
                same = axis & (np.linalg.norm(pose[:, 2:4] - f[2:4], axis=1) <= FAILED_TILT)
            else:
                same = pose[:, -2:] @ f[-2:] >= np.cos(np.radians(FAILED_PUSH_DEG))
            similar |= near & same
        return similar

    def _decide(self, observation, grasp_only: bool) -> Action:
        # Grasp-only (paper, appendix): the last step network, which values the grasp of this step alone.
        t = self.agent.horizon - 1 if grasp_only else self.step_network
        heightmap = observation.heightmap
        preferred = preferred_pixels(self.agent, observation)
        self._note_scene(heightmap)
        # One encoder pass per primitive and decision; the heads at the preferred pixels only while the
        # critic search's rankings stay among them (module docstring), else at every pixel.
        sparse = self.agent.config.critic_search and preferred is not None and not self.full_maps
        maps = self.agent.predict_maps(heightmap, t=t, keep_embedding=True,
                                       pixels=np.argwhere(preferred) if sparse else None)
        if self.agent.config.critic_search:
            pixels = self._search_pixels(maps, preferred, grasp_only)
            if pixels is None:
                maps, sparse = self._whole_maps(heightmap, t, maps), False
                pixels = self._search_pixels(maps, preferred, grasp_only)
            searched = self._critic_search(heightmap, t, preferred, maps, pixels, observation, grasp_only)
            if searched is not None:
                action, unlikely = searched
                if unlikely and self.agent.config.unlikely_grasps_after == "heuristic":
                    action = self._heuristic_for_unlikely_grasp(observation, grasp_only) or action
                return self._remember(action)
            # Nothing on the objects passes the checks: the fallback below would take the best feasible pixel,
            # bare floor as a rule (a grasp of nothing, e.g. seed 1013's last cube in a corner). The
            # heuristic's searches find the shift out of the corner or the grasp along the wall (ours).
            stuck = preferred is not None and preferred.any() and self.heuristic is not None
            if stuck and self.agent.config.heuristic_when_stuck:
                scripted = self.heuristic.act(observation, 0, grasp_only)
                scripted.why = "nothing on the objects passed the checks"
                return self._remember(scripted)
        if sparse:  # the feasibility masks rank every pixel
            maps = self._whole_maps(heightmap, t, maps)
        maps, masks = feasibility_masks(self.agent, self.validator, heightmap, t, grasp_only, preferred=preferred,
                                        maps=maps)
        if not any(m.any() for m in masks.values()):  # no candidate is feasible: check the whole map
            maps, masks = feasibility_masks(self.agent, self.validator, heightmap, t, grasp_only,
                                            candidates=heightmap.shape[-2] * heightmap.shape[-1],
                                            preferred=preferred, maps=maps)
        ranked = []  # (q, primitive, row, col) of every pixel that passed the batch check
        self.last_q_maps = {}
        for p, mask in masks.items():
            q = maps[p]["q"][0].numpy()
            self.last_q_maps[p] = np.where(mask, q, -np.inf)
            ranked += [(float(q[r, c]), p, int(r), int(c)) for r, c in np.argwhere(mask)]
        # Preferred (object) pixels of either primitive first, then by Q.
        ranked.sort(key=lambda item: (preferred is not None and not preferred[item[2], item[3]], -item[0]))
        ranked = self._untried(ranked)
        if not ranked:  # nothing passes the batch check: answer with the best grasp anyway
            q = maps[Primitive.GRASP]["q"][0].numpy()
            r, c = np.unravel_index(int(np.argmax(q)), q.shape)
            ranked = [(float(q[r, c]), Primitive.GRASP, int(r), int(c))]
        # The best candidates in turn through the exact check (IK + collision queries, as the env will do),
        # so a greedy policy does not repeat an action the arm cannot reach.
        attempts = [Action(p, r, c, maps[p]["action"][0, :, r, c].numpy().astype(np.float64), q_value=q_value,
                           source="policy") for q_value, p, r, c in ranked[:EXACT_CHECKS]]
        first = attempts[0]
        chosen = self.validator.first_feasible(attempts, heightmap)
        if chosen is not None:
            return self._remember(chosen)
        # None of the actor's own poses is reachable there: search orientations at the best pixels (paper,
        # Exploration Heuristics: "searching feasible orientations for a given translation") and take the
        # feasible one the critic values most.
        return self._remember(self._orientation_search(heightmap, t, ranked, grasp_only, maps) or first)

    def _heuristic_for_unlikely_grasp(self, observation, grasp_only: bool) -> Action | None:
        """The heuristic's action in place of a grasp that the critic search chose although it is below
        ``grasp_success_floor`` (no likelier grasp passed the checks; 16 % of those held close to the walls):
        its grasp along an object's principal axis or its shift off the wall. None when there is no
        heuristic or mask, or when its action fails the exact check (the policy's grasp stands then)."""
        if self.heuristic is None or getattr(observation, "mask", None) is None:  # the heuristic reads the mask
            return None
        scripted = self.heuristic.act(observation, 0, grasp_only)
        if self.validator.first_feasible([scripted], observation.heightmap) is None:
            return None
        scripted.why = f"the likeliest feasible grasp holds with p < {self.agent.config.grasp_success_floor:g} by Phi_1"
        return scripted

    def _whole_maps(self, heightmap: np.ndarray, t: int, maps: dict) -> dict:
        """The heads at every pixel, on the encoder output of ``maps`` (no second encoder pass)."""
        return self.agent.predict_maps(heightmap, t=t, keep_embedding=True,
                                       embeddings={p: m["embedding"] for p, m in maps.items()})

    def _search_pixels(self, maps: dict, preferred: np.ndarray | None,
                       grasp_only: bool) -> dict[Primitive, list[tuple[int, int]]] | None:
        """Per primitive the SEARCH_PIXELS best-ranked untried pixels, SEARCH_SPACING apart (fewer if the
        map has no more); None when a ranking reaches a pixel where the heads did not run (NaN Q)."""
        out = {}
        for p in (Primitive.GRASP, Primitive.SHIFT):
            if grasp_only and p == Primitive.SHIFT:
                continue
            q = maps[p]["q"][0].numpy()
            pixels: list[tuple[int, int]] = []
            for flat in _ranking(q, preferred):
                r, c = divmod(int(flat), q.shape[1])
                if np.isnan(q[r, c]):
                    return None
                if self._was_tried(p, r, c) or any(abs(r - r2) + abs(c - c2) <= SEARCH_SPACING for r2, c2 in pixels):
                    continue
                pixels.append((r, c))
                if len(pixels) == SEARCH_PIXELS:
                    break
            out[p] = pixels
        return out

    def _critic_search(self, heightmap: np.ndarray, t: int, preferred: np.ndarray | None, maps: dict,
                       pixels_by_primitive: dict[Primitive, list[tuple[int, int]]], observation=None,
                       grasp_only: bool = False) -> tuple[Action, bool] | None:
        """Maximizes Q over parameters more thoroughly than the actor alone: at the pixels of
        :meth:`_search_pixels`, the actor's parameters and a fixed grid (:func:`search_grid`), and with
        ``heuristic_candidates`` the heuristic's candidate poses at untried pixels, are batch checked and
        scored by the critic; the best in turn through the exact check. Returns the first that passes and
        whether it is a grasp unlikely to hold (:meth:`_unlikely_grasps`), None when none passes. Poses like
        a failed action's go last, then unlikely grasps, then pixels off the objects; Phi_0 ranks within
        each group."""
        found = []  # (sort key, q, primitive, row, col, params)
        proposals = []
        rested, self._deferred = self._deferred, False  # the floor defers grasps for one shift at a time
        if self.heuristic is not None and observation is not None:
            for prim, a, w in self.heuristic.candidates(observation, grasp_only):
                fresh = np.array([not self._was_tried(prim, int(r), int(c)) for r, c in w], bool)
                if fresh.any():
                    proposals.append((prim, np.asarray(a, np.float64)[fresh], np.asarray(w)[fresh]))
        for p, pixels in pixels_by_primitive.items():
            actor = maps[p]["action"][0].numpy()
            grid = search_grid(p)
            params = np.concatenate([np.vstack([actor[:, r, c][None], grid]) for r, c in pixels])
            where = np.repeat(np.array(pixels), len(grid) + 1, axis=0)
            extra = [(a, w) for prim, a, w in proposals if prim == p]
            if extra:
                params = np.concatenate([params] + [a for a, _ in extra])
                where = np.concatenate([where] + [w for _, w in extra])
            ok = np.asarray(self.validator.batch_feasible(p, params, heightmap, where), bool)
            if not ok.any():
                continue
            params, where = params[ok], where[ok]
            # fp32 (ours): in bf16 a median 12 of 16 yaws tied, and the sort then kept the grid's first.
            values = self.agent.critic_values(maps[p]["embedding"], p, t, where, params,
                                              bf16=False if self.agent.config.search_fp32 else None)
            ties = self.rng.random(len(values))
            like_failed = self._like_failed(p, params, where)  # last, whatever the critic says (ours)
            unlikely = self._unlikely_grasps(heightmap, p, t, where, params, rested)  # after likelier grasps (ours)
            for v, (r, c), a, tie, again, weak in zip(values, where, params, ties, like_failed, unlikely):
                first = preferred is None or bool(preferred[r, c])
                found.append(((bool(again), bool(weak), not first, -float(v), tie), float(v), p, int(r), int(c), a))
        found.sort(key=lambda item: item[0])
        self.last_q_maps = {p: maps[p]["q"][0].numpy() for p in maps}
        # Through the exact check primitive by primitive (the one with the best candidate first), each
        # with its own budget, so a shift is found when no grasp is reachable. The check fails mostly for
        # reasons of the place (the arm, the wall), so at most two variants per pixel go to it.
        by_primitive: dict[Primitive, list] = {}
        for item in found:
            by_primitive.setdefault(item[2], []).append(item)
        after_shifts = self.agent.config.unlikely_grasps_after == "shifts"

        def order(p):  # the primitive with the best candidate first; "grasps": as if no grasp were unlikely
            if after_shifts:
                return by_primitive[p][0][0]
            return min(item[0][:1] + item[0][2:] for item in by_primitive[p])

        for p in sorted(by_primitive, key=order):
            per_pixel: dict[tuple[int, int], int] = {}
            attempts, weak = [], []
            for key, q_value, _, r, c, a in by_primitive[p]:
                if per_pixel.get((r, c), 0) >= 2:
                    continue
                per_pixel[(r, c)] = per_pixel.get((r, c), 0) + 1
                attempts.append(Action(p, r, c, a.astype(np.float64), q_value=q_value, source="policy"))
                weak.append(key[1])
                if len(attempts) == SEARCH_EXACT_CHECKS:
                    break
            chosen = self.validator.first_feasible(attempts, heightmap)
            if chosen is not None:
                self._deferred = (after_shifts and chosen.primitive == Primitive.SHIFT
                                  and any(item[0][1] for item in found))
                return chosen, next((w for a, w in zip(attempts, weak) if a is chosen), False)
        return None

    def _unlikely_grasps(self, heightmap: np.ndarray, primitive: Primitive, t: int, where: np.ndarray,
                         params: np.ndarray, rested: bool) -> np.ndarray:
        """(N,) bool: grasp candidates whose success probability by the last step network (Phi_1) is below
        ``grasp_success_floor`` (ours); they go after likelier grasps, and with ``unlikely_grasps_after``
        "shifts" after the shifts too. Phi_0, which ranks the search, values a grasp and what may follow it;
        Phi_1 is trained (BCE) on whether a grasp held alone, and close to the walls it told the policy's
        executed grasps apart far better (AUC 0.95 against 0.81 on 183 grasps of held-out seeds, README).
        Its encoder runs only here, for the grasps.

        ``rested``: the last decision shifted while grasps were deferred, so none are now (a grasp is deferred
        for one shift at a time). Phi_1 has not seen every object: on unseen ones (cans, balls) it puts most
        grasps below the floor, and deferring them after the shifts, every time or one shift at a time, cost
        completion there (README)."""
        floor = self.agent.config.grasp_success_floor
        last = self.agent.horizon - 1
        if primitive != Primitive.GRASP or floor <= 0.0 or t == last or not len(params) or rested:
            return np.zeros(len(params), bool)
        embedding = self.agent.embedding(heightmap, Primitive.GRASP, last)
        success = self.agent.critic_values(embedding, Primitive.GRASP, last, where, params, bf16=False)
        return success < floor

    def _orientation_search(self, heightmap: np.ndarray, t: int, ranked: list, grasp_only: bool,
                            maps: dict) -> Action | None:
        pixels_by_primitive: dict[Primitive, list[tuple[int, int]]] = {}
        for _, p, r, c in ranked:
            chosen = pixels_by_primitive.setdefault(p, [])
            if len(chosen) < SEARCH_PIXELS and all(abs(r - r2) + abs(c - c2) > SEARCH_SPACING for r2, c2 in chosen):
                chosen.append((r, c))
        candidates = []  # (q, primitive, row, col, params)
        for p, pixels in pixels_by_primitive.items():
            if grasp_only and p == Primitive.SHIFT:
                continue
            actor = maps[p]["action"][0].numpy()
            base = [actor[:, r, c] for r, c in pixels]
            params, where = [], []
            for (r, c), a in zip(pixels, base):
                for variant in _orientation_variants(p, a):
                    params.append(variant)
                    where.append((r, c))
            params, where = np.array(params), np.array(where)
            ok = self.validator.batch_feasible(p, params, heightmap, where)
            if not ok.any():
                continue
            params, where = params[ok], where[ok]
            q = self.agent.critic_values(maps[p]["embedding"], p, t, where, params)
            candidates += [(float(v), p, int(rc[0]), int(rc[1]), a) for v, rc, a in zip(q, where, params)]
        candidates.sort(key=lambda item: -item[0])
        return self.validator.first_feasible([Action(p, r, c, a.astype(np.float64), q_value=q_value, source="policy")
                                              for q_value, p, r, c, a in candidates[:EXACT_CHECKS]], heightmap)


def _pose_vectors(primitive: Primitive, params: np.ndarray) -> np.ndarray:
    """Normalized parameters (N, |a|) -> the critic's periodic pose code (N, k) (``model.encode_actions``):
    continuous across the yaw wrap and the same for the hand's half turn. Grasps: (cos 2 yaw, sin 2 yaw,
    tilt vector, ...); shifts end with the push direction (cos, sin)."""
    return encode_actions(primitive, torch.as_tensor(np.asarray(params, np.float32)), "periodic").double().numpy()


_GRIDS: dict[Primitive, np.ndarray] = {}


def search_grid(primitive: Primitive) -> np.ndarray:
    """Normalized parameter grid of the critic search. Grasp: 8 yaws x 5 pitches x 2 widths. Shift: 8 push
    directions x hand yaw along / across the push x 5 pitches x 2 distances, no roll."""
    primitive = Primitive(primitive)
    if primitive not in _GRIDS:
        rows = []
        if primitive == Primitive.GRASP:
            for yaw in np.linspace(-np.pi / 2, np.pi / 2, 8, endpoint=False):
                for pitch in np.radians([0, 15, -15, 30, -30]):
                    for width in (0.05, 0.08):
                        rows.append([pitch, yaw, width])
        else:
            for direction in np.linspace(-np.pi, np.pi, 8, endpoint=False):
                for turn in (0.0, np.pi / 2):
                    for pitch_deg in (0, 20, -20, 30, -30):
                        yaw, roll, pitch = A.wrap_yaw(direction + turn, 0.0, np.radians(pitch_deg))
                        for distance in (0.05, 0.08):
                            rows.append([roll, pitch, yaw, distance, direction])
        _GRIDS[primitive] = np.array([A.normalize(primitive, np.array(r)) for r in rows])
    return _GRIDS[primitive]


def _orientation_variants(primitive: Primitive, normalized: np.ndarray) -> list[np.ndarray]:
    """The actor's parameters with other tilts and yaws (normalized), the actor's own first."""
    physical = A.denormalize(primitive, normalized)
    yaw_i, (roll_i, pitch_i) = A.YAW_INDEX[primitive], A.ROLL_PITCH_INDEX[primitive]
    out = [np.asarray(normalized, dtype=np.float64)]
    for d_yaw in (0.0, np.pi / 4, -np.pi / 4, np.pi / 2):
        for pitch in np.radians([0, 15, -15, 30, -30]):
            v = physical.copy()
            yaw, roll, pitch_w = A.wrap_yaw(v[yaw_i] + d_yaw, v[roll_i] if roll_i is not None else 0.0, pitch)
            v[yaw_i], v[pitch_i] = yaw, pitch_w
            if roll_i is not None:
                v[roll_i] = roll
            out.append(A.normalize(primitive, v))
    return out
