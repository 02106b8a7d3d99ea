"""How far the demonstrations' shifts moved an object, against the shift lookahead's prediction at full share
(picking/policies/hybrid_sac/lookahead.py): the measurement behind DRAG_SHARE and PUSH_SHARE.

On the stored shifts of a replay file (the one command's demonstrations; no evaluation seed) with one object in
the bin before and after (object cells: height above HEIGHT_CELL), the move of the object's centre along the
push against the predicted move with both shares 1 (the whole push when the hand lands on the object, the rest
of it after the fingers reach it from beside, clipped at the walls), for hands landing on the object and beside
it; the medians of their ratio are the shares.

With ``--policy``, also whether the lookahead's gain foretells the real one: on ``--gains`` stored shifts drawn at
random, Phi_1's best batch-feasible grasp on the moved object (lookahead.best_grasp) now, on the predicted
heightmap and on the stored heightmap after the shift (object cells within 8 cells of where it was), and the
correlation of the predicted gain with the gain after the shift.

    python benchmarks/lookahead_moves.py --replay runs/final/demonstrations/replay.npz \
        --policy models/policies/default.pt --out docs/results/lookahead/moves.json
"""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np

from picking import action_space as A
from picking.action_space import Primitive
from picking.atomic import write_text
from picking.policies.hybrid_sac import lookahead

HEIGHT_CELL = 0.008  # m above the floor: a cell of an object


def heightmap(data, i: int, after: bool = False) -> np.ndarray:
    prefix = "next_" if after else ""
    return np.concatenate([np.asarray(data[prefix + "rgb"][i], np.float32) / 255.0,
                           np.asarray(data[prefix + "height"][i], np.float32)[None]])


def gains(data, policy_file: str, count: int) -> dict:
    """Phi_1's best grasp on the shifted object: now, predicted, after (module docstring)."""
    import torch

    from picking.policies.hybrid_sac.policy import HybridSACPolicy
    from picking.scenario import load_scenario
    from picking.validation import Validator

    torch.set_num_threads(2)
    validator = Validator(load_scenario("close_to_wall"))  # the cell's geometry; the scene's objects play no part
    agent = HybridSACPolicy.from_checkpoint(torch.load(policy_file, weights_only=True), validator).agent
    shifts = np.nonzero(np.asarray(data["primitive"]) == int(Primitive.SHIFT))[0]
    rows = []
    for i in np.random.default_rng(0).choice(shifts, min(count, len(shifts)), replace=False):
        now_map, after_map = heightmap(data, i), heightmap(data, i, after=True)
        _, labels = cv2.connectedComponents((now_map[3] > HEIGHT_CELL).astype(np.uint8), connectivity=8)
        label, move = lookahead.predicted_moves(labels, np.asarray(data["pixel"][i])[None],
                                                np.asarray(data["params"][i], np.float64)[None])
        region = labels == label[0]
        near = cv2.dilate(region.astype(np.uint8), np.ones((17, 17), np.uint8)).astype(bool) & (after_map[3] > HEIGHT_CELL)
        if label[0] == 0 or not near.any():
            continue

        def best(hm, cells):
            embedding = agent.embedding(hm, Primitive.GRASP, agent.horizon - 1, bf16=False)
            return lookahead.best_grasp(agent, validator, hm, embedding, cells)

        predicted_map = lookahead.moved_heightmap(now_map, labels, int(label[0]), move[0])
        moved = np.clip(np.argwhere(region) + np.rint(move[0]).astype(int), 0, np.array(labels.shape) - 1)
        rows.append((best(now_map, np.argwhere(region)), best(predicted_map, moved), best(after_map, np.argwhere(near))))
    now, predicted, after = np.array(rows).T
    low = now < 0.25
    return {"policy": policy_file, "shifts": len(rows), "mean_now": round(float(now.mean()), 3),
            "mean_predicted": round(float(predicted.mean()), 3), "mean_after": round(float(after.mean()), 3),
            "correlation_predicted_gain_real_gain": round(float(np.corrcoef(predicted - now, after - now)[0, 1]), 3),
            "now_below_0.25": int(low.sum()),
            "correlation_below_0.25": round(float(np.corrcoef(predicted[low] - now[low], after[low] - now[low])[0, 1]), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--replay", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--shifts", type=int, default=3000, help="stored shifts to look at (the first ones)")
    parser.add_argument("--policy", help="a hybrid SAC policy file: also the lookahead's gains against the real ones")
    parser.add_argument("--gains", type=int, default=250, help="stored shifts drawn for the gains (seed 0)")
    args = parser.parse_args()
    with np.load(args.replay) as stored:  # each array read once (an npz entry is read whole on every access)
        data = {k: stored[k] for k in ("primitive", "pixel", "params", "rgb", "height", "next_rgb", "next_height")}
    index = np.nonzero(np.asarray(data["primitive"]) == int(Primitive.SHIFT))[0][: args.shifts]
    cases: dict[str, list[tuple[float, float, float]]] = {"landed_on_it": [], "from_beside": []}
    for i in index:
        before = np.asarray(data["height"][i], np.float32) > HEIGHT_CELL
        after = np.asarray(data["next_height"][i], np.float32) > HEIGHT_CELL
        count, labels = cv2.connectedComponents(before.astype(np.uint8), connectivity=8)
        if count != 2 or cv2.connectedComponents(after.astype(np.uint8), connectivity=8)[0] != 2:
            continue  # one object before and after: its move is the move of its centre
        pixel, params = np.asarray(data["pixel"][i])[None], np.asarray(data["params"][i], np.float64)[None]
        direction = A.denormalize(Primitive.SHIFT, params)[0, 4]
        unit = np.array([np.cos(direction), np.sin(direction)])
        label, move = lookahead.predicted_moves(labels, pixel, params, drag_share=1.0, push_share=1.0)  # full share
        if label[0] == 0:
            continue
        actual = float((np.argwhere(after).mean(0) - np.argwhere(before).mean(0)) @ unit)
        landed = labels[pixel[0, 0], pixel[0, 1]] > 0
        cases["landed_on_it" if landed else "from_beside"].append((actual, float(np.hypot(*move[0])), float(i)))
    result = {"replay": args.replay, "shifts_looked_at": len(index), "height_cell_m": HEIGHT_CELL}
    for name, rows in cases.items():
        rows = np.array(rows).reshape(-1, 3)
        moved, predicted = rows[:, 0], rows[:, 1]
        result[name] = {"shifts": len(rows),
                        "median_move_along_the_push_cells": round(float(np.median(moved)), 2) if len(rows) else None,
                        "median_predicted_move_at_share_1_cells": round(float(np.median(predicted)), 2)
                        if len(rows) else None,
                        "median_ratio": round(float(np.median(moved / np.maximum(predicted, 1e-6))), 3)
                        if len(rows) else None,
                        "share_moving_over_1_cell": round(float(np.mean(moved > 1.0)), 3) if len(rows) else None}
    result["shares"] = {"drag": lookahead.DRAG_SHARE, "push": lookahead.PUSH_SHARE}
    if args.policy:
        result["gains"] = gains(data, args.policy, args.gains)
    write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
