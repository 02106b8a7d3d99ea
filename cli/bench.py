"""`picking-cli bench`: wall-clock timings of the cell on this machine (medians over several runs)."""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from .arguments import non_negative_int


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", default="random", help="scene to time (default: random)")
    p.add_argument("--episodes", type=int, default=4, help="episodes to run the heuristic in (default: 4)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _median(values) -> float | None:
    return round(statistics.median(values), 4) if values else None


def _render_ms(station) -> float:
    """One fresh RGB + depth render from the wrist camera's pose (the sensor's outputs are cached, so
    this renders through SceneGraph directly, as the sensor does)."""
    from picking.cell import camera_cores

    color, depth = camera_cores(station.scenario)
    query = station.output("render_query_object")
    X_WC = station.output("camera.pose")
    world = station.scene_graph.world_frame_id()
    t = time.perf_counter()
    query.RenderColorImage(color, world, X_WC)
    query.RenderDepthImage(depth, world, X_WC)
    return 1e3 * (time.perf_counter() - t)


def main(args: argparse.Namespace) -> int:
    from picking.action_space import ACTION_DIMS, Primitive
    from picking.env import PickingEnv
    from picking.policies.heuristic import HeuristicPolicy
    from picking.primitives import Action

    t0 = time.perf_counter()
    env = PickingEnv(args.scene)
    build_s = time.perf_counter() - t0
    policy = HeuristicPolicy(env.validator, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    resets, sim_rates, captures, renders, grasps, shifts, validations, batch = [], [], [], [], [], [], [], []
    validations_feasible = []
    for episode in range(args.episodes):
        seed = args.seed + episode
        t = time.perf_counter()
        obs, info = env.reset(seed)
        resets.append(time.perf_counter() - t)
        stats = info["reset"]
        sim_rates.append(stats["wall_s"] / max(stats["simulated_s"], 1e-9))
        for _ in range(3):
            renders.append(_render_ms(env.station))
            t = time.perf_counter()
            env.capture()
            captures.append(1e3 * (time.perf_counter() - t))
        # Exact validation of random candidates, and the batch check over a whole map.
        for _ in range(10):
            prim = Primitive(int(rng.integers(2)))
            action = Action(prim, int(rng.integers(60)), int(rng.integers(80)), rng.uniform(-1, 1, ACTION_DIMS[prim]))
            validations.append(env.validator.check(action, obs.heightmap).ms)
        for prim in Primitive:
            t = time.perf_counter()
            env.feasible_mask(prim, rng.uniform(-1, 1, (60 * 80, ACTION_DIMS[prim])))
            batch.append(1e3 * (time.perf_counter() - t))
        done = False
        while not done:
            action = policy.act(obs)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            if info["feasible"]:
                (grasps if action.primitive == Primitive.GRASP else shifts).append(info["timings"]["step_s"])
                validations_feasible.append(info["timings"]["validate_ms"])
    result = {
        "scene": args.scene,
        "episodes": args.episodes,
        "build_s": round(build_s, 3),
        "reset_wall_s": _median(resets),
        "wall_s_per_sim_s_settling": _median(sim_rates),
        "render_rgbd_ms": _median(renders),
        "capture_heightmap_ms": _median(captures),
        "validation_ms_per_candidate": _median(validations),  # random candidates (most fail early)
        "validation_ms_feasible": _median(validations_feasible),  # full IK path + collision queries
        "batch_validation_ms_per_map": _median(batch),
        "grasp_wall_s": _median(grasps),
        "shift_wall_s": _median(shifts),
        "grasps_timed": len(grasps),
        "shifts_timed": len(shifts),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:32s} {v}")
    return 0
