"""Which step network tells the policy's own grasps apart? Phi_0 and Phi_1 at the grasps a greedy policy
executes, against whether they held.

Runs seeded episodes of a scene with the policy as evaluation runs it (``--grasp-success-floor`` overrides
the file's field; 0 is the paper's ranking by Phi_0 alone). At every grasp the policy executes, both step
networks' critics value that very pixel and parameter set in fp32: Phi_0 (real-valued, the one the critic
search ranks by: the grasp and what may follow) and Phi_1 (the last step network, BCE-trained on whether a
grasp held: a probability). Reports each one's ROC AUC against the outcome and the success rate of the
grasps by Phi_1's probability. Only grasps the policy chose (a source not from the heuristic) count.

    .venv/bin/python benchmarks/grasp_critics.py --scene close_to_wall --episodes 40 --seed 2000 \\
        --grasp-success-floor 0 --workers 2 --out docs/results/grasp_floor/critics_wall_2000.json
    .venv/bin/python benchmarks/grasp_critics.py --summarize docs/results/grasp_floor/critics_wall_2000.json
    .venv/bin/python benchmarks/grasp_critics.py --scene close_to_wall --episodes 25 --seed 7000 \\
        --decisions networks --out docs/results/grasp_floor/critics_wall_networks_7000.json
    .venv/bin/python benchmarks/grasp_critics.py --scene close_to_wall --episodes 25 --seed 7000 \\
        --decisions networks --set policy.unlikely_grasps_after=grasps --set policy.stuck_grasp_floor=0 \\
        --alternatives --out docs/results/grasp_floor/critics_wall_networks_7000_final30k_alternatives.json

``--alternatives``: at each grasp below the floor (Phi_1 < 0.25), what else there was. The heuristic's shift
on the same observation (its wall search, then its sampled one; both checks), Phi_0 of it against Phi_0 of
the grasp, whether its pixel is an object pixel the search prefers and its rank there by the shift Q-map
(the critic search looks at the best 8). Nothing of it reaches the policy: it only asks.
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.critic_auc import roc_auc  # noqa: E402  (after the repo is on the path)
from cli.arguments import add_decision_arguments, decision_overrides, positive_int  # noqa: E402
from picking.primitives import FROM_HEURISTIC  # noqa: E402

PROBABILITY_BINS = (0.0, 0.25, 0.5, 0.75, 0.9, 1.0)  # 0.25: the shipped grasp_success_floor


def grasp_values(agent, heightmap: np.ndarray, action) -> tuple[float, float]:
    """(Phi_0, Phi_1) of one grasp, fp32 heads on each network's own encoder output."""
    from picking.action_space import Primitive

    where, params = np.array([[action.row, action.col]]), np.asarray(action.params)[None]
    values = []
    for t in (0, agent.horizon - 1):
        embedding = agent.embedding(heightmap, Primitive.GRASP, t)
        values.append(float(agent.critic_values(embedding, Primitive.GRASP, t, where, params, bf16=False)[0]))
    return values[0], values[1]


def heuristic_shift_there(agent, heuristic, obs, phi0_grasp: float) -> dict:
    """``--alternatives``: the heuristic's shift on this observation, valued by Phi_0 (see the docstring)."""
    from picking.action_space import Primitive
    from picking.policies.hybrid_sac.policy import preferred_pixels

    shift = heuristic.propose_shift(obs)
    if shift is None:
        return {"heuristic_shift": False}
    preferred = preferred_pixels(agent, obs)
    on_object = preferred is not None and bool(preferred[shift.row, shift.col])
    if on_object:  # one encoder pass: the shift Q-map at the object pixels, and the embedding Phi_0 reads
        maps = agent.predict_maps(obs.heightmap, t=0, keep_embedding=True, pixels=np.argwhere(preferred))
        embedding, q = maps[Primitive.SHIFT]["embedding"], maps[Primitive.SHIFT]["q"][0].numpy()
        rank = int((q[preferred] > q[shift.row, shift.col]).sum())
    else:
        embedding, rank = agent.embedding(obs.heightmap, Primitive.SHIFT, 0), None
    phi0 = float(agent.critic_values(embedding, Primitive.SHIFT, 0, np.array([[shift.row, shift.col]]),
                                     np.asarray(shift.params)[None], bf16=False)[0])
    return {"heuristic_shift": True, "heuristic_shift_phi0": phi0, "phi0_prefers_shift": phi0 > phi0_grasp,
            "heuristic_shift_preferred": on_object, "heuristic_shift_q_rank": rank}


class GraspLog:
    """The env, logging each grasp the policy chose: both step networks' values on the observation it was
    chosen on, and whether it held. Episodes run through ``evaluation.run_episode`` (its loop and stopping
    rules). ``heuristic``: also what it would have shifted at grasps below the floor (``--alternatives``)."""

    def __init__(self, env, agent, heuristic=None):
        self.env, self.agent, self.grasps, self.seed, self.obs = env, agent, [], None, None
        self.heuristic = heuristic

    def __getattr__(self, name):  # scenario, validator, ... as the env's
        return getattr(self.env, name)

    def reset(self, seed):
        self.seed = seed
        self.obs, info = self.env.reset(seed)
        return self.obs, info

    def step(self, action):
        from picking.action_space import Primitive

        values = None
        if action.primitive == Primitive.GRASP and action.source not in FROM_HEURISTIC:
            values = grasp_values(self.agent, self.obs.heightmap, action)
        extra = {}
        if values is not None and self.heuristic is not None and values[1] < PROBABILITY_BINS[1]:
            extra = heuristic_shift_there(self.agent, self.heuristic, self.obs, values[0])
        self.obs, reward, terminated, truncated, info = self.env.step(action)
        if values is not None:
            self.grasps.append({"seed": self.seed, "row": action.row, "col": action.col, "phi0": values[0],
                                "phi1": values[1], "held": bool(info["success"]), "feasible": bool(info["feasible"]),
                                "source": action.source, **extra})
        return self.obs, reward, terminated, truncated, info


def run_seeds(task: tuple[str, str, list[int], float | None, str, dict]) -> list[dict]:
    scene, policy_path, seeds, floor, decisions, overrides, alternatives = task
    import torch

    torch.set_num_threads(1)
    from picking.env import PickingEnv
    from picking.evaluation import run_episode
    from picking.policies import make_policy

    env = PickingEnv(scene, mode="train")
    policy = make_policy(policy_path, env, seed=0, warm_up=True, decisions=decisions, overrides=overrides)
    if floor is not None:
        policy.agent.config.grasp_success_floor = float(floor)
    heuristic = None
    if alternatives:
        from picking.policies.heuristic import HeuristicPolicy

        heuristic = HeuristicPolicy(env.validator, seed=0)
    log = GraspLog(env, policy.agent, heuristic)
    for seed in seeds:
        run_episode(log, policy, seed)
    return log.grasps


def summarize(grasps: list[dict]) -> dict:
    held = np.array([g["held"] for g in grasps], bool)
    phi0 = np.array([g["phi0"] for g in grasps], float)
    phi1 = np.array([g["phi1"] for g in grasps], float)
    bins = []
    for lo, hi in itertools.pairwise(PROBABILITY_BINS):
        inside = (phi1 >= lo) & ((phi1 < hi) if hi < 1.0 else (phi1 <= hi))
        bins.append({"phi1_from": lo, "phi1_to": hi, "grasps": int(inside.sum()),
                     "held": float(held[inside].mean()) if inside.any() else None})
    by_source = {}  # who chose the grasp (records before 2026-12-24 have no source)
    for source in sorted({g.get("source", "unknown") for g in grasps}):
        mine = [g for g in grasps if g.get("source", "unknown") == source]
        low = [g for g in mine if g["phi1"] < PROBABILITY_BINS[1]]
        by_source[source] = {"grasps": len(mine), "held": sum(g["held"] for g in mine),
                             "below_floor": len(low), "below_floor_held": sum(g["held"] for g in low)}
    out = {"grasps": len(grasps), "held": float(held.mean()) if len(held) else None,
           "auc_phi0": roc_auc(phi0, held), "auc_phi1": roc_auc(phi1, held), "by_phi1": bins,
           "by_source": by_source}
    asked = [g for g in grasps if "heuristic_shift" in g]  # --alternatives
    if asked:
        shifts = [g for g in asked if g["heuristic_shift"]]
        ranks = [g["heuristic_shift_q_rank"] for g in shifts if g["heuristic_shift_q_rank"] is not None]
        out["below_floor_alternatives"] = {
            "grasps": len(asked), "held": sum(g["held"] for g in asked),
            "heuristic_shift_feasible": len(shifts),
            "phi0_prefers_heuristic_shift": sum(g["phi0_prefers_shift"] for g in shifts),
            "heuristic_shift_on_preferred_pixel": sum(g["heuristic_shift_preferred"] for g in shifts),
            "heuristic_shift_pixel_in_best_8": sum(r < 8 for r in ranks),
            "heuristic_shift_q_rank_median": float(np.median(ranks)) if ranks else None}
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default="models/policies/default.pt")
    p.add_argument("--scene", default="close_to_wall")
    p.add_argument("--episodes", type=positive_int, default=40)
    p.add_argument("--seed", type=int, default=2000, help="first seed (the tables use 1000-1099)")
    p.add_argument("--grasp-success-floor", type=float, default=None,
                   help="override the policy file's grasp_success_floor (0: Phi_0 ranks alone, the paper)")
    add_decision_arguments(p)
    p.add_argument("--alternatives", action="store_true",
                   help="at grasps below the floor, also ask the heuristic for its shift (module docstring)")
    p.add_argument("--workers", type=positive_int, default=2)
    p.add_argument("--out", help="also write the JSON here")
    p.add_argument("--summarize", metavar="JSON", help="only summarize the records of an earlier --out file again")
    args = p.parse_args()
    if args.summarize:
        earlier = json.loads(Path(args.summarize).read_text())
        print(json.dumps({k: v for k, v in {**earlier, **summarize(earlier["records"])}.items() if k != "records"},
                         indent=1))
        return 0
    seeds = list(range(args.seed, args.seed + args.episodes))
    workers = min(args.workers, len(seeds))
    overrides = decision_overrides(args.policy_set)
    tasks = [(args.scene, args.policy, seeds[k::workers], args.grasp_success_floor, args.decisions, overrides,
              args.alternatives) for k in range(workers)]
    if workers == 1:
        grasps = run_seeds(tasks[0])
    else:
        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            grasps = [g for part in pool.map(run_seeds, tasks) for g in part]
    grasps.sort(key=lambda g: g["seed"])
    result = {"policy": args.policy, "scene": args.scene, "seeds": [seeds[0], seeds[-1]],
              "grasp_success_floor": args.grasp_success_floor, "decisions": args.decisions,
              "policy_overrides": overrides, "alternatives": args.alternatives, **summarize(grasps),
              "records": grasps}
    text = json.dumps(result, indent=1)
    print(json.dumps({k: v for k, v in result.items() if k != "records"}, indent=1))
    if args.out:
        from picking import atomic

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        atomic.write_text(args.out, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
