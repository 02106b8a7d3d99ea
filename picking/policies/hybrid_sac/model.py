"""Networks of the hybrid SAC policy (paper, Method / Architecture and appendix "Network setting").

One :class:`FCN` per step network and primitive. For a heightmap ``s`` (B, 4, H, W) it computes

* ``embedding`` (B, 64, H, W): the Pixel Encoder's per-pixel state;
* the action map ``A`` (B, |a|, H, W): a tanh-squashed Gaussian per pixel, in the normalized [-1, 1]
  parameter space of :mod:`picking.action_space` (the pixel itself gives x, y);
* the Q map (B, 1, H, W): the Critic on concat(State Bridge(embedding), Action Bridge(action)).

What the critic output *means* depends on the step network (see :class:`HybridPolicyNetworks`): the last
step network (t = H-1, 0-based; the paper's t = H) outputs a **logit**, and its Q value is
``sigmoid(logit)``, the probability of a successful grasp (BCE-trained); earlier step networks output the
**real-valued** Q directly (MSE-trained). :meth:`HybridPolicyNetworks.q_value` applies that rule.

All "1x1 conv" heads are :class:`PointwiseMLP` modules: the same weights run as 1x1 convolutions on maps
or as Linear layers on gathered (N, C) pixel embeddings, so the critic can be evaluated only at the
replay's pixels (:meth:`FCN.critic_at`) without running the 256-channel heads on the whole map, and a
greedy decision runs actor and critic only at the pixels it ranks (:meth:`FCN.heads` with ``pixels``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from picking import action_space as A
from picking.action_space import ACTION_DIMS, Primitive
from picking.policies.pose_code import periodic_code

from .configuration import HybridSACConfig
from .features import ORIENTATION_CHANNELS, STEERED_ACROSS, OrientationFeatures, steered_along, steered_offsets
from .layers import HEIGHTMAP_CHANNELS, PixelEncoder, PointwiseMLP, PrepackedConvs

# Rows of the heads' matmuls at gathered pixels are padded to a multiple of this: MKL's fp32 GEMM computes
# fewer than 16 rows, and the last M mod 16 rows, with other kernels than whole blocks, 1 ulp apart from the
# whole map's rows (measured; bf16's oneDNN kernels gave equal rows either way). Equal rows, equal choices.
ROW_BLOCK = 16
# ... and, at a decision's gathered pixels, to a multiple of this (itself a multiple of ROW_BLOCK): oneDNN
# builds a bf16 kernel for every new matrix shape (~9 ms the first time, measured), and the object pixels of a
# decision take a new count every time; a few shapes serve them all, at most 127 spare rows (~1 ms).
ROW_BUCKET = 128
PRIMITIVES = (Primitive.GRASP, Primitive.SHIFT)
_NAMES = {Primitive.GRASP: "grasp", Primitive.SHIFT: "shift"}


def primitive_name(primitive: Primitive) -> str:
    return _NAMES[Primitive(primitive)]


def encoded_dims(primitive: Primitive, encoding: str) -> int:
    """Width of the critic's action input for ``encoding`` (see :func:`encode_actions`)."""
    if encoding == "normalized":
        return ACTION_DIMS[Primitive(primitive)]
    return 5 if Primitive(primitive) == Primitive.GRASP else 9


def encode_actions(primitive: Primitive, actions: torch.Tensor, encoding: str) -> torch.Tensor:
    """Normalized parameters (N, |a|) in [-1, 1] -> the critic's action input (N, encoded_dims).

    * ``normalized`` (paper): the parameters as they are. Yaw jumps at +-90 degrees, where the hand's
      half-turn symmetry also flips the sign of pitch (and roll): poses either side are physically close and
      far apart in code.
    * ``periodic`` (ours): the closing axis as a doubled angle (cos 2 yaw, sin 2 yaw) and each tilt as a
      vector in the world (sin pitch cos yaw, sin pitch sin yaw; the same for roll), continuous across the
      wrap and unchanged by the half turn (pitch, yaw) -> (-pitch, yaw + pi); width and distance stay
      normalized; the push direction as (cos, sin).
    """
    if encoding == "normalized":
        return actions
    return periodic_code(primitive, actions)


def squashed_gaussian(
    mean: torch.Tensor,
    log_std: torch.Tensor,
    deterministic: bool,
    generator: torch.Generator | None = None,
    dim: int = -1,
    with_log_prob: bool = True,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """tanh(N(mean, std)) sample (or tanh(mean)) and its log-probability summed over ``dim`` (None without
    ``with_log_prob``: a greedy decision needs none).

    Uses the change-of-variables correction log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)).
    Computed in float32 whatever the input dtype.
    """
    mean, log_std = mean.float(), log_std.float()
    if deterministic and not with_log_prob:
        return torch.tanh(mean), None
    std = log_std.exp()
    if deterministic:
        u = mean
    else:
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device="cpu").to(mean.device)
        u = mean + std * noise
    action = torch.tanh(u)
    if not with_log_prob:
        return action, None
    log_prob = -0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    log_prob = log_prob - 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return action, log_prob.sum(dim)


class FCN(nn.Module):
    """Pixel Encoder + State/Action Bridges + Actor + Critic of one primitive and one step network."""

    def __init__(self, action_dim: int, config: HybridSACConfig | None = None,
                 primitive: Primitive | None = None):
        super().__init__()
        config = config or HybridSACConfig()
        self.action_dim = int(action_dim)
        if primitive is None:  # only the paper's encoding needs no primitive
            primitive = next(p for p in PRIMITIVES if ACTION_DIMS[p] == self.action_dim)
        self.primitive = Primitive(primitive)
        self.action_encoding = config.action_encoding
        self.critic_fusion = config.critic_fusion
        self.log_std_min, self.log_std_max = float(config.log_std_min), float(config.log_std_max)
        mean = torch.tensor([config.rgb_mean] * 3 + [config.height_offset], dtype=torch.float32)
        std = torch.tensor([config.rgb_std] * 3 + [config.height_scale], dtype=torch.float32)
        self.register_buffer("input_mean", mean.view(1, 4, 1, 1), persistent=False)
        self.register_buffer("input_std", std.view(1, 4, 1, 1), persistent=False)
        c, h = int(config.encoder_width), int(config.head_channels)  # the paper's 64 and 256 by default
        self.encoder = PixelEncoder(HEIGHTMAP_CHANNELS, c, width=c)
        # ours: the embedding carries the height's local orientation beside the encoder's 64 channels
        self.orientation = OrientationFeatures() if config.orientation_features else None
        if self.orientation is not None:
            c += ORIENTATION_CHANNELS
        self.state_bridge = PointwiseMLP((c, 64, 64))
        # ours: the critic also reads the embedding at points laid out in the gripper's frame (turned by the
        # action's yaw), where the fingers would land: the local geometry in the hand's own axes
        self.steered = config.steered_critic
        if self.steered:
            self.steered_channels = int(config.steered_channels)
            self.steered_along = steered_along(int(config.steered_reach))
            self.steered_projection = PointwiseMLP((c, self.steered_channels))
            points = len(STEERED_ACROSS) * len(self.steered_along)
            self.steered_bridge = PointwiseMLP((2 * self.steered_channels * points, 64, 64))
        self.action_bridge = PointwiseMLP((encoded_dims(self.primitive, self.action_encoding), 64, 64))
        self.actor = PointwiseMLP((c, h, h, h, 2 * self.action_dim))
        self.critic = PointwiseMLP((128, h, h, h, 1))

    # ----- whole maps -----
    def embed(self, heightmap: torch.Tensor) -> torch.Tensor:
        """(B, 4, H, W) float heightmap (RGB in [0, 1], height in m) -> embedding (B, C, H, W): the Pixel
        Encoder's 64 channels (+ 3 orientation channels with ``orientation_features``)."""
        return self.complete_embedding(self.encoder(self.encoder_input(heightmap)), heightmap)

    def encoder_input(self, heightmap: torch.Tensor) -> torch.Tensor:
        """The heightmap normalized (in fp32 whatever the weights' dtype), in the encoder's dtype."""
        x = (heightmap.float() - self.input_mean) / self.input_std
        return x.to(self.encoder.conv_in.weight.dtype)

    def complete_embedding(self, embedding: torch.Tensor, heightmap: torch.Tensor,
                           features: torch.Tensor | None = None) -> torch.Tensor:
        """The encoder's output with the orientation channels appended (when configured); ``features``:
        those channels of this heightmap already computed (they have no weights)."""
        # channels last (channel stride 1) stays so, also for a channel slice of the stacked encoder's output
        channels_last = embedding.stride(1) == 1
        if self.orientation is not None:
            if features is None:
                features = self.orientation(heightmap[:, 3:4])
            embedding = torch.cat([embedding, features.to(embedding.dtype)], dim=1)
        return embedding.contiguous(memory_format=torch.channels_last) if channels_last else embedding

    def _mean_log_std(self, out: torch.Tensor, dim: int) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = out.float().chunk(2, dim=dim)
        log_std = torch.tanh(log_std)  # CleanRL: smooth clamp into [log_std_min, log_std_max]
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (log_std + 1.0)
        return mean, log_std

    @staticmethod
    def to_points(maps: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B*H*W, C) pixel vectors (a view for channels_last maps)."""
        b, c, h, w = maps.shape
        return maps.permute(0, 2, 3, 1).reshape(b * h * w, c)

    @staticmethod
    def to_map(points: torch.Tensor, b: int, h: int, w: int) -> torch.Tensor:
        """(B*H*W, C) -> (B, C, H, W) (channels_last strides)."""
        return points.reshape(b, h, w, -1).permute(0, 3, 1, 2)

    def _steered_map(self, embedding: torch.Tensor, actions: torch.Tensor) -> torch.Tensor | None:
        """Steered features at every pixel (B*H*W, 64) for per-pixel actions (B*H*W, |a|), or None."""
        if not self.steered:
            return None
        b, _, h, w = embedding.shape
        rows, cols = torch.meshgrid(torch.arange(h, device=embedding.device), torch.arange(w, device=embedding.device),
                                    indexing="ij")
        pixels = torch.stack([rows.reshape(-1), cols.reshape(-1)], -1).expand(b, h * w, 2)
        return self.steered_features(embedding, pixels, actions)

    def forward(
        self, heightmap: torch.Tensor, deterministic: bool = True, generator: torch.Generator | None = None
    ) -> dict[str, torch.Tensor]:
        """All maps: embedding (B,64,H,W), action (B,|a|,H,W) in [-1,1], log_prob (B,H,W), q (B,1,H,W),
        mean and log_std (B,|a|,H,W) (pre-tanh Gaussian).

        ``q`` is the raw critic output (a logit for the last step network, a value otherwise) at the
        pixel's own action (tanh(mean) when ``deterministic``, else a sample).
        """
        embedding = self.embed(heightmap)
        return {"embedding": embedding, **self.heads(embedding, deterministic=deterministic, generator=generator)}

    def heads(self, embedding: torch.Tensor, pixels: torch.Tensor | None = None, deterministic: bool = True,
              generator: torch.Generator | None = None, log_prob: bool = True) -> dict[str, torch.Tensor]:
        """Actor and critic on an embedding (B, C, H, W): action, log_prob, q, mean, log_std as in
        :meth:`forward`, as maps; with ``pixels`` (B, K, 2) only there, as rows (B*K, ...) (q (B*K,)).
        ``log_prob`` False: none computed or returned.

        At every pixel the heads cost more than the encoder; a decision that needs them at a few hundred
        pixels runs them only there. Every row is computed on its own (pointwise layers, sampling at the
        row's pixel), and with the rows padded to whole GEMM blocks (ROW_BUCKET) the numbers are bit for bit
        the whole map's at that pixel, when the map's H*W is itself a multiple of ROW_BLOCK (60 x 80 is).
        """
        b, _, h, w = embedding.shape
        if pixels is None:
            points = self.to_points(embedding)
        else:
            k = pixels.shape[1]
            pad = -k % ROW_BUCKET
            pixels = torch.cat([pixels, pixels[:, -1:].expand(b, pad, 2)], dim=1) if pad else pixels
            points = self.gather(embedding, pixels)
        mean, log_std = self.actor_points(points)
        action, log_prob = squashed_gaussian(mean, log_std, deterministic, generator, dim=-1, with_log_prob=log_prob)
        if pixels is None:
            steered = self._steered_map(embedding, action)
        else:
            steered = self.steered_features(embedding, pixels, action) if self.steered else None
        q = self.critic_points(points, action, steered=steered)
        if pixels is not None:
            rows = {"action": action, "log_prob": log_prob, "q": q, "mean": mean, "log_std": log_std}
            return {name: v.reshape(b, k + pad, *v.shape[1:])[:, :k].reshape(b * k, *v.shape[1:])
                    for name, v in rows.items() if v is not None}
        maps = {
            "action": self.to_map(action, b, h, w),
            "q": q.reshape(b, 1, h, w),
            "mean": self.to_map(mean, b, h, w),
            "log_std": self.to_map(log_std, b, h, w),
        }
        return maps if log_prob is None else {**maps, "log_prob": log_prob.reshape(b, h, w)}

    # ----- single pixels -----
    @staticmethod
    def gather(embedding: torch.Tensor, pixels: torch.Tensor) -> torch.Tensor:
        """Pixel embeddings at ``pixels``: (B, 2) -> (B, C), or (B, K, 2) -> (B*K, C); pixels are (row, col)."""
        b, c, h, w = embedding.shape
        pixels = pixels.long()
        index = pixels[..., 0] * w + pixels[..., 1]  # (B,) or (B, K)
        if embedding.stride(1) == 1:  # channels last: rows of the pixel vectors (a view), one copy
            rows = index + h * w * torch.arange(b, device=index.device).view(-1, *([1] * (index.dim() - 1)))
            return FCN.to_points(embedding).index_select(0, rows.reshape(-1))
        flat = embedding.flatten(2)  # (B, C, H*W)
        if index.dim() == 1:
            return flat[torch.arange(b, device=flat.device), :, index]
        k = index.shape[1]
        out = torch.gather(flat, 2, index.unsqueeze(1).expand(b, c, k))  # (B, C, K)
        return out.transpose(1, 2).reshape(b * k, c)

    def actor_points(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, 64) pixel embeddings -> pre-tanh mean, log_std, each (N, |a|), float32."""
        return self._mean_log_std(self.actor.forward_points(points), dim=-1)

    def critic_points(self, points: torch.Tensor, actions: torch.Tensor, detach_params: bool = False,
                      steered: torch.Tensor | None = None) -> torch.Tensor:
        """(N, C) pixel embeddings and (N, |a|) normalized actions -> raw critic output (N,).

        ``steered``: (N, 64) features of :meth:`steered_features` (required with ``steered_critic``; use
        :meth:`query`, which computes them)."""
        actions = encode_actions(self.primitive, actions, self.action_encoding).to(points.dtype)
        state = self.state_bridge.forward_points(points, detach_params)
        if self.steered:
            if steered is None:
                raise ValueError("a steered critic needs its steered features: call FCN.query")
            state = state + steered.to(state.dtype)
        action = self.action_bridge.forward_points(actions, detach_params)
        # concat (paper): the action is one input among 128; product (ours): the action's features gate the
        # pixel's, so a parameter can change Q at every pixel differently (FiLM-like multiplicative fusion).
        second = action if self.critic_fusion == "concat" else state * action
        return self.critic.forward_points(torch.cat([state, second], dim=-1), detach_params).squeeze(-1)

    def steered_features(self, embedding: torch.Tensor, pixels: torch.Tensor, actions: torch.Tensor,
                         detach_params: bool = False) -> torch.Tensor:
        """(N, 64): the embedding sampled (bilinear) at points in the gripper's frame around each pixel.

        ``pixels`` as in :meth:`gather` ((B, 2) or (B, K, 2)), ``actions`` (N, |a|) normalized, N = B or B*K.
        Differentiable in the action's yaw (through the sampling positions), so the actor's gradient sees
        how Q changes as the hand turns.
        """
        b, _, h, w = embedding.shape
        pixels = pixels.reshape(b, -1, 2).to(torch.float32)
        k = pixels.shape[1]
        spec = A.PARAMETERS[self.primitive][A.YAW_INDEX[self.primitive]]
        u = actions.float().clamp(-1.0, 1.0)[:, A.YAW_INDEX[self.primitive]]
        yaw = spec.low + (u + 1.0) * 0.5 * (spec.high - spec.low)
        where = pixels.reshape(-1, 1, 2) + steered_offsets(yaw, self.steered_along)  # (N, P, 2) rows, cols
        grid = torch.stack([(2.0 * where[..., 1] + 1.0) / w - 1.0, (2.0 * where[..., 0] + 1.0) / h - 1.0], -1)
        n_points = where.shape[1]
        proj = self.steered_projection.layers[0]
        if embedding.stride(1) == 1:  # channels last: a matmul on the pixel vectors (a view), ~3x the 1x1 conv
            projected = self.steered_projection.forward_points(self.to_points(embedding), detach_params)
            projected = self.to_map(projected.float(), b, h, w).contiguous()
        else:
            weight, bias = (proj.weight.detach(), proj.bias.detach()) if detach_params else (proj.weight, proj.bias)
            projected = F.conv2d(embedding, weight.to(embedding.dtype), bias.to(embedding.dtype)).float()
        sampled = F.grid_sample(projected, grid.reshape(b, k * n_points, 1, 2), mode="bilinear",
                                padding_mode="border", align_corners=False)  # (B, S, K*P, 1)
        sampled = sampled.reshape(b, self.steered_channels, k, n_points)  # (B, S, K, P), contiguous
        # The hand's half turn maps point i onto point P-1-i (the pattern is point-symmetric): sums and
        # absolute differences of the pairs do not change under it, so Q does not jump at the yaw wrap.
        mirrored = sampled.flip(-1)
        features = torch.cat([sampled + mirrored, (sampled - mirrored).abs_()], dim=-1)  # (B, S, K, 2P)
        features = features.to(proj.weight.dtype).permute(0, 2, 1, 3).reshape(b * k, -1)  # (B*K, S*2P)
        return self.steered_bridge.forward_points(features, detach_params)

    def query(self, embedding: torch.Tensor, pixels: torch.Tensor, actions: torch.Tensor,
              detach_params: bool = False, detach_embedding: bool = False) -> torch.Tensor:
        """Raw critic output (N,) at ``pixels`` (as in :meth:`gather`) of an embedding map for actions (N, |a|).
        ``detach_embedding``: no gradient into the embedding (the actor loss); the actions keep theirs."""
        if detach_embedding:
            embedding = embedding.detach()
        points = self.gather(embedding, pixels)
        steered = self.steered_features(embedding, pixels, actions, detach_params) if self.steered else None
        return self.critic_points(points, actions, detach_params, steered)

    def critic_at(self, heightmap: torch.Tensor, pixels: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Raw critic output (B,) at one pixel (B, 2) per heightmap for actions (B, |a|); no actor needed."""
        return self.query(self.embed(heightmap), pixels, actions)


class HybridPolicyNetworks(nn.Module):
    """All FCNs: ``fcn(t, primitive)`` for step network t in 0..H-1 (H=2: Phi_0, Phi_1) and each primitive.

    Step network ``t`` (0-based) answers for steps with ``t`` steps of look-ahead removed: the paper's
    Phi_0 (its steps t < H) is ``t = 0`` and Phi_1 (its step t = H) is ``t = H-1 = 1``.

    * ``t = H-1`` (last): the critic outputs a logit; Q = sigmoid(logit) in [0, 1] is the predicted
      probability that the action's grasp succeeds (reward 1); trained with BCE against y = r.
    * ``t < H-1``: the critic outputs Q directly (a real number, expected discounted number of successes
      within the remaining steps); trained with MSE against y = r + gamma * max_{phi, pixel} Q_{t+1}(s').
    """

    def __init__(self, config: HybridSACConfig | None = None):
        super().__init__()
        self.config = config or HybridSACConfig()
        self.horizon = int(self.config.horizon)
        self.steps = nn.ModuleList(
            nn.ModuleDict({primitive_name(p): FCN(ACTION_DIMS[p], self.config, p) for p in PRIMITIVES})
            for _ in range(self.horizon)
        )
        # t -> (the encoders' parameter versions, their stacked copy), for inference (see embeddings())
        self._stacked_encoders: dict[tuple[int, tuple[Primitive, ...]], tuple] = {}
        self._last_orientation: tuple[torch.Tensor, torch.Tensor] | None = None  # (height, its features)

    def __getstate__(self) -> dict:
        # copies (deepcopy, pickle) leave out the stacked encoders: their prepacked oneDNN weights are opaque
        # tensors that cannot be copied, and a copy rebuilds them from its own weights on first use anyway
        return {**super().__getstate__(), "_stacked_encoders": {}, "_last_orientation": None}

    def fcn(self, t: int, primitive: Primitive) -> FCN:
        return self.steps[t][primitive_name(primitive)]

    def embeddings(self, heightmap: torch.Tensor, t: int,
                   primitives: tuple[Primitive, ...] = PRIMITIVES) -> dict[Primitive, torch.Tensor]:
        """Step network ``t``'s embedding of ``heightmap`` per primitive of ``primitives`` (:meth:`FCN.embed`).

        Without autograd, the primitives' encoders run as one stacked encoder (:meth:`PixelEncoder.stacked`)
        with prepacked oneDNN weights (:class:`PrepackedConvs`), the same numbers, and the weight-free
        orientation channels are computed once. One encoder alone gains the prepacked weights (8-15 %)."""
        fcns = {p: self.fcn(t, p) for p in primitives}
        if torch.is_grad_enabled() or torch.is_autocast_enabled("cpu"):
            return {p: fcn.embed(heightmap) for p, fcn in fcns.items()}
        encoders = [fcn.encoder for fcn in fcns.values()]
        params = [q for e in encoders for q in e.parameters()]
        key = (tuple(q._version for q in params), tuple(q.data_ptr() for q in params))
        cached = self._stacked_encoders.get((t, primitives))
        if cached is None or cached[0] != key:
            cached = (key, PixelEncoder.stacked(encoders), PrepackedConvs())
            self._stacked_encoders[t, primitives] = cached
        _, encoder, prepacked = cached
        first = fcns[primitives[0]]
        x = first.encoder_input(heightmap)
        out = encoder(x, prepacked if PrepackedConvs.available(x, encoder.conv_in.weight) else None)
        features = self._orientation_features(first, heightmap[:, 3:4]) if first.orientation is not None else None
        c = out.shape[1] // len(primitives)
        return {p: fcn.complete_embedding(out[:, i * c:(i + 1) * c], heightmap, features)
                for i, (p, fcn) in enumerate(fcns.items())}

    def _orientation_features(self, fcn: FCN, height: torch.Tensor) -> torch.Tensor:
        """``fcn.orientation(height)``, kept for the last height seen (inference only): the channels have no
        weights, and a decision asks for them again with Phi_1's embedding of the same heightmap (ours)."""
        last = self._last_orientation
        if last is not None and torch.equal(last[0], height):  # False for another shape
            return last[1]
        features = fcn.orientation(height)
        self._last_orientation = (height.clone(), features)
        return features

    def is_last(self, t: int) -> bool:
        return t == self.horizon - 1

    def network_index(self, step: int) -> int:
        """Step network used at 0-based episode step ``step``: min(step, H-1) (Phi_0 first, then Phi_1)."""
        return min(max(int(step), 0), self.horizon - 1)

    def q_value(self, t: int, raw: torch.Tensor) -> torch.Tensor:
        """Critic output -> Q: sigmoid for the last step network (probability), identity otherwise."""
        return torch.sigmoid(raw.float()) if self.is_last(t) else raw.float()

    def q_maps(self, heightmap: torch.Tensor, t: int, pixels: torch.Tensor | None = None,
               embeddings: dict[Primitive, torch.Tensor] | None = None) -> dict[Primitive, dict[str, torch.Tensor]]:
        """Per primitive: embedding, greedy (tanh(mean)) action map, its Q map (B, H, W) (as Q, see
        :meth:`q_value`), and the Gaussian's mean and log_std maps.

        ``pixels`` (K, 2) (row, col): the heads run at those pixels of every heightmap only; the maps are
        NaN elsewhere. ``embeddings`` {Primitive: (B, C, H, W)}: these heightmaps' embeddings from an
        earlier call, so the encoders do not run again (the whole maps after a call with ``pixels``).
        """
        out = {}
        embeddings = self.embeddings(heightmap, t) if embeddings is None else embeddings
        for p in PRIMITIVES:
            fcn = self.fcn(t, p)
            embedding = embeddings[p]
            if pixels is None:
                maps = fcn.heads(embedding)
            else:
                b, _, h, w = embedding.shape
                where = pixels.to(embedding.device).long().expand(b, -1, 2)
                rows = fcn.heads(embedding, where, log_prob=False)
                rows["q"] = rows["q"][:, None]
                maps = {name: _scatter(rows[name], where, h, w) for name in ("action", "q", "mean", "log_std")}
            out[p] = {
                "embedding": embedding,
                "action": maps["action"],
                "q": self.q_value(t, maps["q"][:, 0]),
                "mean": maps["mean"],
                "log_std": maps["log_std"],
            }
        return out


def _scatter(rows: torch.Tensor, pixels: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Rows (B*K, C) at ``pixels`` (B, K, 2) -> maps (B, C, H, W) in float32, NaN at every other pixel."""
    b, k, _ = pixels.shape
    flat = torch.full((b, h * w, rows.shape[-1]), math.nan, dtype=torch.float32, device=rows.device)
    index = (pixels[..., 0] * w + pixels[..., 1]).unsqueeze(-1).expand(b, k, rows.shape[-1])
    flat.scatter_(1, index, rows.float().reshape(b, k, -1))
    return flat.reshape(b, h, w, -1).permute(0, 3, 1, 2)
