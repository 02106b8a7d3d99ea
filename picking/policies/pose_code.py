"""The periodic code of a primitive's pose, shared by the hybrid SAC critic's input
(``hybrid_sac.model.encode_actions``) and the episode memory's "same pose" test (``episode_memory``)."""

from __future__ import annotations

import torch

from picking import action_space as A
from picking.action_space import Primitive


def periodic_code(primitive: Primitive, actions: torch.Tensor) -> torch.Tensor:
    """Normalized parameters (N, |a|) in [-1, 1] -> (N, k): the closing axis as a doubled angle (cos 2 yaw,
    sin 2 yaw) and each tilt as a vector in the world (sin pitch cos yaw, sin pitch sin yaw; the same for
    roll), continuous across the yaw wrap and unchanged by the hand's half turn (pitch, yaw) -> (-pitch,
    yaw + pi); width and distance stay normalized; the push direction as (cos, sin)."""
    primitive = Primitive(primitive)
    spec = A.PARAMETERS[primitive]
    low = torch.tensor([p.low for p in spec], dtype=torch.float32, device=actions.device)
    high = torch.tensor([p.high for p in spec], dtype=torch.float32, device=actions.device)
    u = actions.float().clamp(-1.0, 1.0)
    physical = low + (u + 1.0) * 0.5 * (high - low)
    yaw = physical[:, A.YAW_INDEX[primitive]]
    cos_yaw, sin_yaw = torch.cos(yaw), torch.sin(yaw)
    roll_i, pitch_i = A.ROLL_PITCH_INDEX[primitive]
    pitch = torch.sin(physical[:, pitch_i])
    columns = [torch.cos(2 * yaw), torch.sin(2 * yaw), pitch * cos_yaw, pitch * sin_yaw]
    if primitive == Primitive.GRASP:
        columns.append(u[:, 2])  # width
    else:
        roll = torch.sin(physical[:, roll_i])
        direction = physical[:, A.DIRECTION_INDEX[primitive]]
        columns += [roll * cos_yaw, roll * sin_yaw, u[:, 3], torch.cos(direction), torch.sin(direction)]
    return torch.stack(columns, dim=-1).to(actions.dtype)
