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
preferred pixels than SEARCH_PIXELS), when nothing is preferred, and for the fallback's feasibility masks,
they run at every pixel on the same encoder output: the same choice as whole maps (tests check it).
``full_maps`` runs them at every pixel on every decision, for viewers of the Q-maps (``picking-cli run``
sets it when it records); without it ``last_q_maps`` is NaN where the heads did not run."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from picking import action_space as A
from picking.action_space import Primitive
from picking.perception import object_pixels
from picking.policies.episode_memory import EpisodeMemory
from picking.policies.handoffs import DecisionHandoffs
from picking.primitives import Action

from .algorithm import HybridSAC
from .configuration import HybridSACConfig
from .lookahead import lookahead_gains
from .model import ROW_BUCKET
from .scene_networks import SceneNetworks
from .search import (
    EXACT_CHECKS,
    SEARCH_PIXELS,
    SEARCH_SPACING,
    actor_draws,
    feasibility_masks,
    leaning_draws,
    orientation_search,
    pixel_ranking,
    primitive_order,
    ranked_feasible,
    search_grid,
    search_order,
)

SEARCH_EXACT_CHECKS = 16  # exact checks per primitive in the critic search
NEAR_SHIFT_CELLS = 12  # cells (L1, 6 cm) around an unlikely grasp where near_shifts looks for a shift
NEAR_SHIFT_WHY = "in place of a grasp"  # how a near shift's ``why`` begins (benchmarks tell near shifts by it)


def preferred_pixels(agent: HybridSAC, observation) -> np.ndarray | None:
    """Pixels ranked before all others (the grown object mask), or None to rank by Q alone."""
    if not agent.config.act_on_objects:
        return None
    return object_pixels(getattr(observation, "mask", None), agent.config.object_margin_cells)


class HybridSACPolicy:
    """``act(observation, step, grasp_only)`` for evaluation and bin sessions (greedy)."""

    name = "hybrid_sac"

    def __init__(self, agent: HybridSAC, validator, seed: int = 0, step_network: int = 0, full_maps: bool = False):
        self.agent = agent
        self.validator = validator
        self.step_network = step_network  # receding horizon: always one step of look-ahead (Phi_0)
        self.full_maps = full_maps  # heads at every pixel every time (whole Q-maps for a viewer); same choices
        self.last_q_maps: dict[Primitive, np.ndarray] = {}
        self.handoffs = DecisionHandoffs(agent.config, validator, seed)  # every handoff to the heuristic
        self.networks = SceneNetworks(agent)  # kept while the heightmap stays the same (a refused action)
        self.reset(seed)

    @classmethod
    def from_checkpoint(cls, checkpoint: dict[str, Any], validator, seed: int = 0,
                        decisions: dict[str, Any] | None = None) -> HybridSACPolicy:
        """The greedy policy of a policy file; ``decisions`` overrides its decision fields
        (``configuration.DECISION_FIELDS``)."""
        config = HybridSACConfig.from_dict({**checkpoint["config"], **(decisions or {}), "use_bf16": None,
                                            "device": "cpu"})
        agent = HybridSAC(config)
        agent.networks.load_state_dict(checkpoint["networks"])
        agent.networks.eval()
        return cls(agent, validator, seed)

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
        self.memory = EpisodeMemory(tabu=self.agent.config.tabu, failed_poses=self.agent.config.failed_pose_memory)
        self._deferred = False  # the last decision shifted while the floor deferred grasps (grasp_success_floor)
        # whether _hopeless left a grasp, whether the stuck search's next round runs (_stuck_round) and the
        # critic search's batch check passed any
        self._left_hopeless, self._draws_fit, self._batch_passed = False, True, False
        self.networks.clear()
        self.handoffs.reset(seed)

    @property
    def heuristic(self):
        """The heuristic the handoffs use (None when none is switched on)."""
        return self.handoffs.heuristic

    @property
    def failures_in_a_row(self) -> int:
        """Failed actions in a row as the mask shows them (``heuristic_after_failures``)."""
        return self.memory.failures_in_a_row

    def act(self, observation, step: int = 0, grasp_only: bool = False) -> Action:
        mask = getattr(observation, "mask", None)
        self.memory.observe(mask)
        action = self.handoffs.after_failures(observation, self.failures_in_a_row, step, grasp_only)
        if action is None:
            action = self._decide(observation, grasp_only)
        self.memory.chose(action, mask)
        return action

    def _decide(self, observation, grasp_only: bool) -> Action:
        # Grasp-only (paper, appendix): the last step network, which values the grasp of this step alone.
        t = self.agent.horizon - 1 if grasp_only else self.step_network
        heightmap = observation.heightmap
        preferred = preferred_pixels(self.agent, observation)
        self.memory.note_scene(heightmap)
        self._left_hopeless, self._draws_fit = False, True
        # One encoder pass per primitive and decision; the heads at the preferred pixels only while the
        # critic search's rankings stay among them (module docstring), else at every pixel.
        sparse = self.agent.config.critic_search and preferred is not None and not self.full_maps
        maps = self.networks.maps(heightmap, t, pixels=np.argwhere(preferred) if sparse else None)
        if self.agent.config.critic_search:
            pixels = self._search_pixels(maps, preferred, grasp_only)
            if pixels is None:
                maps, sparse = self._whole_maps(heightmap, t, maps), False
                pixels = self._search_pixels(maps, preferred, grasp_only)
            searched = self._critic_search(heightmap, t, preferred, maps, pixels, observation, grasp_only)
            if searched is not None:
                action, unlikely = searched
                if unlikely:
                    action = (self.handoffs.for_unlikely_grasp(observation, grasp_only)
                              or self._shift_near(observation, t, preferred, maps, action, grasp_only) or action)
                return self.memory.remember(action)
            # nothing on the objects passed: the heuristic's wall and corner searches, the networks' sampled
            # search (stuck_rounds rounds, each with fresh draws)
            heuristic = [lambda: self.handoffs.when_stuck(observation, grasp_only, preferred)]
            rounds = [lambda: self._stuck_round(observation, t, preferred, maps, grasp_only)]
            rounds *= self.agent.config.stuck_rounds
            for answer in rounds + heuristic if self.agent.config.heuristic_after_samples else heuristic + rounds:
                if (action := answer()) is not None and not self._hopeless_heuristic(heightmap, action, grasp_only):
                    return self.memory.remember(action)
            if self.agent.config.stuck_samples and not self.agent.config.search_after_samples:
                return self.memory.remember(self._best_unchecked(maps, preferred, grasp_only))
        if sparse:  # the feasibility masks rank every pixel
            maps = self._whole_maps(heightmap, t, maps)
        maps, masks = feasibility_masks(self.agent, self.validator, heightmap, t, grasp_only, preferred=preferred,
                                        maps=maps)
        if not any(m.any() for m in masks.values()):  # no candidate is feasible: check the whole map
            maps, masks = feasibility_masks(self.agent, self.validator, heightmap, t, grasp_only,
                                            candidates=heightmap.shape[-2] * heightmap.shape[-1],
                                            preferred=preferred, maps=maps)
        self.last_q_maps = {p: np.where(mask, maps[p]["q"][0].numpy(), -np.inf) for p, mask in masks.items()}
        ranked = self.memory.untried(ranked_feasible(maps, masks, preferred))
        if not ranked:  # nothing passes the batch check: answer with the best grasp anyway
            q = maps[Primitive.GRASP]["q"][0].numpy()
            r, c = np.unravel_index(int(np.argmax(q)), q.shape)
            ranked = [(float(q[r, c]), Primitive.GRASP, int(r), int(c))]
        # The best candidates in turn through the exact check (IK + collision queries, as the env will do),
        # so a greedy policy does not repeat an action the arm cannot reach.
        attempts = [Action(p, r, c, maps[p]["action"][0, :, r, c].numpy().astype(np.float64), q_value=q_value,
                           source="actor") for q_value, p, r, c in ranked[:EXACT_CHECKS]]
        first = attempts[0]
        chosen = self.validator.first_feasible(attempts, heightmap)
        if chosen is not None:
            return self.memory.remember(chosen)
        # None of the actor's own poses is reachable there: search orientations at the best pixels (paper,
        # Exploration Heuristics: "searching feasible orientations for a given translation") and take the
        # feasible one the critic values most.
        return self.memory.remember(orientation_search(self.agent, self.validator, heightmap, t, ranked, grasp_only,
                                                       maps) or first)

    def _best_unchecked(self, maps: dict, preferred: np.ndarray | None, grasp_only: bool) -> Action:
        """The actor's action at the best-ranked pixel, unchecked, when neither search found a feasible one
        (``search_after_samples`` off; the env refuses it as it refused the old fallback's): a shift with
        ``stuck_shifts_first`` (the stuck search's order), else the primitive valued higher there."""
        best = {}  # {primitive: (Q, row, col)} at its best-ranked pixel
        for p in ((Primitive.GRASP,) if grasp_only else (Primitive.GRASP, Primitive.SHIFT)):
            q = maps[p]["q"][0].numpy()
            r, c = divmod(int(pixel_ranking(np.nan_to_num(q, nan=-np.inf), preferred)[0]), q.shape[1])
            best[p] = (float(q[r, c]), r, c)
        p = Primitive.SHIFT if Primitive.SHIFT in best and self.agent.config.stuck_shifts_first else max(best, key=best.get)
        (q_value, r, c), actions = best[p], maps[p]["action"][0]
        why = (f"nothing passed the checks but grasps that hold with p < {self.agent.config.stuck_grasp_floor:g} by "
               "Phi_1" if self._left_hopeless else "")
        return Action(p, r, c, actions[:, r, c].numpy().astype(np.float64), q_value=q_value, source="actor", why=why)

    def _whole_maps(self, heightmap: np.ndarray, t: int, maps: dict) -> dict:
        """The heads at every pixel, on the encoder output of ``maps`` (no second encoder pass)."""
        return self.networks.maps(heightmap, t, embeddings={p: m["embedding"] for p, m in maps.items()})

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
            for flat in pixel_ranking(q, preferred):
                r, c = divmod(int(flat), q.shape[1])
                if np.isnan(q[r, c]):
                    return None
                if self.memory.was_tried(p, r, c) or any(abs(r - r2) + abs(c - c2) <= SEARCH_SPACING for r2, c2 in pixels):
                    continue
                pixels.append((r, c))
                if len(pixels) == SEARCH_PIXELS:
                    break
            out[p] = pixels
        return out

    def _shift_near(self, observation, t: int, preferred: np.ndarray | None, maps: dict, grasp: Action,
                    grasp_only: bool) -> Action | None:
        """``unlikely_grasps_after: near_shifts`` (ours): in place of a grasp still unlikely to hold, the sampled
        search's best feasible shift at object pixels within NEAR_SHIFT_CELLS of it (the object it cannot
        take: close to the walls a move off the wall exists about half the time, and the step-0 critic rarely
        prefers it to the grasp). The next decision does not defer (one shift at a time); None: the grasp.
        With ``shift_lookahead`` only shifts whose predicted outcome raises Phi_1's best grasp on the object
        they move by at least that much, the most first (lookahead.py)."""
        if self.agent.config.unlikely_grasps_after != "near_shifts" or grasp_only or preferred is None:
            return None
        rows, cols = np.indices(preferred.shape)
        near = preferred & (np.abs(rows - grasp.row) + np.abs(cols - grasp.col) <= NEAR_SHIFT_CELLS)
        shift = self._sampled_search(observation, t, near, maps, grasp_only, primitives=(Primitive.SHIFT,),
                                     least_gain=self.agent.config.shift_lookahead or None)
        self._deferred = shift is not None
        if shift is not None:
            shift.why = f"{NEAR_SHIFT_WHY} that holds with p < {self.agent.config.grasp_success_floor:g} by Phi_1"
        return shift

    def _sampled_search(self, observation, t: int, preferred: np.ndarray | None, maps: dict, grasp_only: bool,
                        primitives: tuple[Primitive, ...] | None = None, least_gain: float | None = None) -> Action | None:
        """Ours (``stuck_samples``): nothing on the objects passed the critic search (an object at a wall or
        in a corner, where few tilts and rolls fit): sampled parameters (``stuck_draws``) at untried object pixels,
        the critic ranks those the batch check passes and the best go in turn through the exact check. The
        networks' own answer where ``heuristic_when_stuck`` hands the decision over; None when none passes.
        ``primitives``: only these are drawn (:meth:`_shift_near`); None: both (grasps only when grasp_only).
        ``least_gain``: see :meth:`_critic_search`; None: -inf with ``shift_lookahead`` (the shifts ranked by it)."""
        n, heightmap = self.agent.config.stuck_samples, observation.heightmap
        if least_gain is None and self.agent.config.shift_lookahead:
            least_gain = -np.inf
        if not n or preferred is None or not preferred.any():
            return None
        pixels = np.argwhere(preferred)
        proposals = {}  # drawn grasps first, then shifts (the draws' order fixes the samples of a seed)
        for p in primitives or ((Primitive.GRASP,) if grasp_only else (Primitive.GRASP, Primitive.SHIFT)):
            where = pixels[self.rng.integers(len(pixels), size=n)]
            params = self.rng.uniform(-1.0, 1.0, size=(n, A.ACTION_DIMS[p]))
            if self.agent.config.stuck_draws == "leaning":  # after the uniform draws: "uniform" repeats them
                params = leaning_draws(p, where, params, self.rng)
            elif self.agent.config.stuck_draws != "uniform":
                params = actor_draws(maps[p], where, params, self.rng, self.agent.config.stuck_draws)
            fresh = ~self.memory.tried_mask(p, where[:, 0], where[:, 1])
            proposals[p] = (p, params[fresh], where[fresh], "sampled")
        if self.agent.config.stuck_shifts_first:  # the shifts alone first, the grasps only when none passes
            groups = [[proposals[p]] for p in (Primitive.SHIFT, Primitive.GRASP) if p in proposals]
        else:
            groups = [list(proposals.values())]
        for group in groups:
            searched = self._critic_search(heightmap, t, preferred, maps, {p: [] for p, *_ in group}, observation,
                                           grasp_only, proposals=group, least_gain=least_gain)
            if searched is not None and not self._hopeless(heightmap, searched[0], grasp_only):
                return searched[0]
        return None

    def _stuck_round(self, observation, t: int, preferred: np.ndarray | None, maps: dict,
                     grasp_only: bool) -> Action | None:
        """One round of the sampled search when stuck (``stuck_rounds``); with ``stuck_rounds_need_feasible``
        none after a round whose draws the batch check passed nowhere."""
        if not self._draws_fit:
            return None
        self._batch_passed = False  # set by the critic search when its batch check passes a candidate
        action = self._sampled_search(observation, t, preferred, maps, grasp_only)
        self._draws_fit = self._batch_passed or not self.agent.config.stuck_rounds_need_feasible
        return action

    def _hopeless(self, heightmap: np.ndarray, action: Action, grasp_only: bool) -> bool:
        """A grasp whose success probability by Phi_1 is below ``stuck_grasp_floor`` (ours). Never with grasps
        only: there a failed grasp is the one way to nudge an object off a wall (close to the walls the floor
        cost 8 points of completion, -14 to -2), and the refused answer counts as a failed grasp. Only the
        grasp the search chose: dropping every candidate below the floor before the exact check measured no
        better (docs/decisions.md)."""
        floor = self.agent.config.stuck_grasp_floor
        if action.primitive != Primitive.GRASP or floor <= 0.0 or grasp_only:
            return False
        hopeless = bool(self._grasp_success(heightmap, np.array([[action.row, action.col]]), action.params[None])[0]
                        < floor)
        self._left_hopeless |= hopeless
        return hopeless

    def _hopeless_heuristic(self, heightmap: np.ndarray, action: Action, grasp_only: bool) -> bool:
        """``heuristic_grasp_floor`` (ours): the heuristic's grasp when stuck, below ``stuck_grasp_floor``."""
        return (action.source == "heuristic" and self.agent.config.heuristic_grasp_floor
                and self._hopeless(heightmap, action, grasp_only))

    def _critic_search(self, heightmap: np.ndarray, t: int, preferred: np.ndarray | None, maps: dict,
                       pixels_by_primitive: dict[Primitive, list[tuple[int, int]]], observation=None,
                       grasp_only: bool = False, proposals: list | None = None,
                       least_gain: float | None = None) -> tuple[Action, bool] | None:
        """Maximizes Q over parameters more thoroughly than the actor alone: at the pixels of
        :meth:`_search_pixels`, the actor's parameters and a fixed grid (:func:`search_grid`), and with
        ``heuristic_candidates`` the heuristic's candidate poses at untried pixels, are batch checked and
        scored by the critic; the best in turn through the exact check. Returns the first that passes and
        whether it is a grasp unlikely to hold (:meth:`_unlikely_grasps`), None when none passes. Poses like
        a failed action's go last, then unlikely grasps, then pixels off the objects; Phi_0 ranks within
        each group, and Phi_1 the grasps with ``grasp_ranking`` "phi1". ``proposals``: (primitive, params,
        pixels, source) scored beside the grid; None: the heuristic's candidate poses (``heuristic_candidates``).
        ``least_gain`` (``shift_lookahead``): shifts go by the gain their predicted outcome gives Phi_1
        (lookahead.py) before Phi_0, those below it dropped."""
        found: dict[Primitive, dict] = {}  # per primitive its candidates, an array per field (SEARCH_KEY among them)
        rested, self._deferred = self._deferred, False  # the floor defers grasps for one shift at a time
        if proposals is None:
            proposals = [(prim, a, w, "heuristic_pose")
                         for prim, a, w in self.handoffs.candidate_poses(observation, grasp_only, self.memory)]
        for p, pixels in pixels_by_primitive.items():
            parts = []  # (params, pixels, source) of each group of candidates
            if pixels:
                actor, grid = maps[p]["action"][0].numpy(), search_grid(p, self.agent.config.shift_grid_rolls)
                parts.append((np.concatenate([np.vstack([actor[:, r, c][None], grid]) for r, c in pixels]),
                              np.repeat(np.array(pixels), len(grid) + 1, axis=0),
                              np.array((["actor"] + ["grid"] * len(grid)) * len(pixels), dtype=object)))
            parts += [(a, w, np.full(len(a), src, object)) for prim, a, w, src in proposals if prim == p and len(a)]
            if not parts:
                continue
            params, where, origin = (np.concatenate(column) for column in zip(*parts))
            if not self.agent.config.actor_proposals:  # the grid (and heuristic poses) alone
                keep = origin != "actor"
                params, where, origin = params[keep], where[keep], origin[keep]
            ok = np.asarray(self.validator.batch_feasible(p, params, heightmap, where,
                                                          half_turn=self.agent.config.batch_half_turn), bool)
            if not ok.any():
                continue
            self._batch_passed = True
            params, where, origin = params[ok], where[ok], origin[ok]
            # fp32 (ours): in bf16 a median 12 of 16 yaws tied, and the sort then kept the grid's first.
            values = self.agent.critic_values(maps[p]["embedding"], p, t, where, params,
                                              bf16=False if self.agent.config.search_fp32 else None)
            gains = np.zeros(len(values))
            if least_gain is not None and p == Primitive.SHIFT and getattr(observation, "mask", None) is not None:
                gains = np.nan_to_num(lookahead_gains(self.agent, self.validator, heightmap, observation.mask, where,
                                                      params, values, self.networks.phi1_embedding(heightmap)),
                                      nan=-np.inf)
                keep = gains >= least_gain
                values, where, params, origin, gains = values[keep], where[keep], params[keep], origin[keep], gains[keep]
                if not keep.any():
                    continue
            ties = self.rng.random(len(values))
            ranks, success = values, None  # within the groups: Phi_0, or for grasps with grasp_ranking "phi1" Phi_1
            if p == Primitive.GRASP and self.agent.config.grasp_ranking == "phi1" and t != self.agent.horizon - 1:
                ranks = success = self._grasp_success(heightmap, where, params)
            found[p] = {
                "like_failed": np.asarray(self.memory.like_failed(p, params, where), bool),  # last (ours)
                "unlikely": self._unlikely_grasps(heightmap, p, t, where, params, rested, success),  # after likelier ones
                "off_objects": (np.zeros(len(values), bool) if preferred is None
                                else ~preferred[where[:, 0], where[:, 1]].astype(bool)),
                "neg_gain": -gains, "neg_rank": -np.asarray(ranks, np.float64), "tie": ties,
                "q": np.asarray(values, np.float64), "where": where, "params": params, "origin": origin}
        self.last_q_maps = {p: maps[p]["q"][0].numpy() for p in maps}
        # Through the exact check primitive by primitive (the one with the best candidate first), each
        # with its own budget, so a shift is found when no grasp is reachable. The check fails mostly for
        # reasons of the place (the arm, the wall), so at most two variants per pixel go to it.
        after_shifts = self.agent.config.unlikely_grasps_after == "shifts"
        for p in sorted(found, key=lambda p: primitive_order(found[p], after_shifts)):
            candidates = found[p]
            per_pixel: dict[tuple[int, int], int] = {}
            attempts, weak = [], []
            for i in search_order(candidates):
                r, c = int(candidates["where"][i, 0]), int(candidates["where"][i, 1])
                if per_pixel.get((r, c), 0) >= 2:
                    continue
                per_pixel[(r, c)] = per_pixel.get((r, c), 0) + 1
                attempts.append(Action(p, r, c, candidates["params"][i].astype(np.float64),
                                       q_value=float(candidates["q"][i]), source=str(candidates["origin"][i])))
                weak.append(bool(candidates["unlikely"][i]))
                if len(attempts) == SEARCH_EXACT_CHECKS:
                    break
            chosen = self.validator.first_feasible(attempts, heightmap)
            if chosen is not None:
                self._deferred = (after_shifts and chosen.primitive == Primitive.SHIFT
                                  and any(f["unlikely"].any() for f in found.values()))
                return chosen, next((w for a, w in zip(attempts, weak) if a is chosen), False)
        return None

    def _unlikely_grasps(self, heightmap: np.ndarray, primitive: Primitive, t: int, where: np.ndarray,
                         params: np.ndarray, rested: bool, success: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: grasp candidates whose success probability by the last step network (Phi_1) is below
        ``grasp_success_floor`` (ours); they go after likelier grasps, and with ``unlikely_grasps_after``
        "shifts" after the shifts too. Phi_0, which ranks the search, values a grasp and what may follow it;
        Phi_1 is trained (BCE) on whether a grasp held alone, and close to the walls it tells the policy's
        executed grasps apart far better (docs/decisions.md, grasp_success_floor).
        Its encoder runs once per decision (_grasp_success).

        ``rested``: the last decision shifted while grasps were deferred, so none are now (a grasp is deferred
        for one shift at a time). Phi_1 has not seen every object: on unseen ones (cans, balls) it puts most
        grasps below the floor, and deferring them after the shifts, every time or one shift at a time, cost
        completion there (README). ``success``: Phi_1's probabilities of these candidates, if already known."""
        floor = self.agent.config.grasp_success_floor
        last = self.agent.horizon - 1
        if primitive != Primitive.GRASP or floor <= 0.0 or t == last or not len(params) or rested:
            return np.zeros(len(params), bool)
        return (self._grasp_success(heightmap, where, params) if success is None else success) < floor

    def _grasp_success(self, heightmap: np.ndarray, where: np.ndarray, params: np.ndarray) -> np.ndarray:
        """(N,) success probability by Phi_1 of grasps ``params`` at ``where``, in fp32; its encoder runs once
        per heightmap (the critic search, the stuck search and the stuck floor all ask it)."""
        return self.agent.critic_values(self.networks.phi1_embedding(heightmap), Primitive.GRASP,
                                        self.agent.horizon - 1, where, params, bf16=False)
