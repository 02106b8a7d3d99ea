"""One episode's tally: its counters, its stopping rules and why it ended, the same wherever an episode runs
(the simulated env, the real cell's session, evaluation records, ``picking-cli run``).

Counting rules, written down once:

* every action counts, whether validation let it run or not (a refused action moves nothing), and is
  counted by who chose it (``by_source``: {source: {executed, rejected, grasps, grasps_held}});
* a grasp counts as attempted whether it ran or not: a refused grasp is a grasp that did not hold, so a
  policy cannot raise its grasp success by choosing grasps the arm cannot make;
* an action *fails* when it neither held an object (grasp) nor moved the objects (shift: at least
  ``SHIFT_MOVED_CELLS`` cells of the object mask changed);
* the episode ends when the source bin is empty (terminated), or is cut off (truncated) at the
  ``max_consecutive_failures``-th failure in a row or at the action cap (``max_actions_per_object`` per object
  at the start), whichever comes first.
"""

from __future__ import annotations

import dataclasses

# Episode seeds. Evaluation plays small seeds (the tables: 1000-1099; tests and benchmarks below 10,000);
# training's and the demonstrations' episodes all lie at or above TRAINING_SEEDS_FROM, so neither ever plays
# an episode that an evaluation scores.
TRAINING_SEEDS_FROM = 10_000_000
DEMONSTRATION_STREAM = 500  # the demonstrations' seed stream beside the online workers' (seed + this)


def training_episode_seed(seed: int, worker: int, episode: int) -> int:
    """The seed of a training (or demonstration) worker's ``episode``-th episode: disjoint per run seed and
    worker (100,003 episodes each), never an evaluation seed."""
    return TRAINING_SEEDS_FROM + seed * 1_000_003 + worker * 100_003 + episode


CONSECUTIVE_FAILURES = "consecutive_failures"
ACTION_CAP = "action_cap"
SOURCE_COUNTS = ("executed", "rejected", "grasps", "grasps_held")


@dataclasses.dataclass
class EpisodeTally:
    seed: int
    objects: int  # objects in the source bin at the start
    max_consecutive_failures: int
    action_cap: int | None = None  # None: no cap (a hand-written log)
    actions: int = 0
    grasps: int = 0
    successful_grasps: int = 0
    shifts: int = 0
    consecutive_failures: int = 0
    objects_left: int = -1  # -1 until set: the objects at the start
    per_object: int | None = None  # the scene's max_actions_per_object behind the cap, for why_it_ended
    by_source: dict = dataclasses.field(default_factory=dict)  # {source: {executed, rejected, grasps, grasps_held}}

    def __post_init__(self) -> None:
        if self.objects_left < 0:
            self.objects_left = self.objects

    @classmethod
    def for_scene(cls, seed: int, objects: int, episode) -> EpisodeTally:
        """The tally under a scene's ``episode`` rules (``picking.scenario.Episode``)."""
        return cls(seed, objects, episode.max_consecutive_failures, objects * episode.max_actions_per_object,
                   per_object=episode.max_actions_per_object)

    def record(self, primitive: str, success: bool, effective: bool = False, failed: bool | None = None,
               objects_left: int | None = None, source: str = "actor", feasible: bool = True) -> bool:
        """Counts one action (``primitive`` "grasp" or "shift") that ``source`` chose and validation let run
        (``feasible``) or refused; returns whether it failed. ``failed`` overrides the rule above (a log's
        own verdict); ``objects_left`` the count after it (else each held grasp clears one object)."""
        counts = self.by_source.setdefault(str(source), dict.fromkeys(SOURCE_COUNTS, 0))
        counts["executed" if feasible else "rejected"] += 1
        counts["grasps"] += primitive == "grasp"
        counts["grasps_held"] += primitive == "grasp" and bool(success)
        self.actions += 1
        self.grasps += primitive == "grasp"
        self.shifts += primitive == "shift"
        self.successful_grasps += int(bool(success))
        failed = not (success or effective) if failed is None else bool(failed)
        self.consecutive_failures = self.consecutive_failures + 1 if failed else 0
        self.objects_left = int(objects_left) if objects_left is not None else max(self.objects_left - int(success), 0)
        return failed

    @property
    def terminated(self) -> bool:
        """The source bin is empty."""
        return self.objects_left == 0

    @property
    def truncated_reason(self) -> str | None:
        """``consecutive_failures`` or ``action_cap`` when a limit cut the episode off, else None."""
        if self.terminated:
            return None
        if self.consecutive_failures >= self.max_consecutive_failures:
            return CONSECUTIVE_FAILURES
        if self.action_cap is not None and self.actions >= self.action_cap:
            return ACTION_CAP
        return None

    @property
    def truncated(self) -> bool:
        return self.truncated_reason is not None

    def counters(self) -> dict:
        """What an env's ``info`` carries of the episode."""
        return {"seed": self.seed, "objects": self.objects, "actions": self.actions, "grasps": self.grasps,
                "successful_grasps": self.successful_grasps, "shifts": self.shifts,
                "consecutive_failures": self.consecutive_failures, "action_cap": self.action_cap}

    def why_it_ended(self, max_actions: int | None = None) -> str:
        """One line for a person: the bin is empty, or which limit stopped the episode (its own, or a
        caller's ``max_actions``)."""
        if self.terminated:
            return f"the source bin is empty after {self.actions} actions"
        left = f"{self.objects_left} objects left"
        reason = self.truncated_reason
        if reason == CONSECUTIVE_FAILURES:
            return (f"stopped after {self.actions} actions: {self.consecutive_failures} failed actions in a row "
                    f"(episode.max_consecutive_failures = {self.max_consecutive_failures}); {left}")
        if reason == ACTION_CAP:
            per = f"{self.per_object} per object" if self.per_object is not None else "episode.max_actions_per_object"
            return f"stopped at the action cap, {self.action_cap} actions ({per}); {left}"
        if max_actions is not None and self.actions >= max_actions:
            return f"stopped after {self.actions} actions (--max-actions); {left}"
        return f"stopped after {self.actions} actions; {left}"
