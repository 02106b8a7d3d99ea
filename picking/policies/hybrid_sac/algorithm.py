"""Hybrid SAC learner (Feldman et al., ICRA 2022, Method / Training and Implementation Details).

Read top to bottom:

1. ``act``: both primitives' FCNs of the step network produce an action map (tanh of the Gaussian mean at
   every pixel) and a Q map; the decision is the primitive and pixel with the highest Q over both maps
   (infeasible pixels masked), with that pixel's parameters (the mean when greedy, a sample otherwise).
2. ``update``: one gradient step of every FCN on one mini-batch:

   * (optional) rotation (paper) and colour (ours) augmentation of the batch (``processing.augment``);
   * bootstrap targets under ``torch.no_grad``: for step network t < H-1,
     ``y_t = r + gamma * (1 - done) * max_{phi, pixel} Q_{t+1}^phi(s')`` using network t+1's greedy Q maps
     (a Polyak copy if ``use_target_network``), infeasible next pixels masked; for the last network
     ``y_{H-1} = r``;
   * critic loss at the stored pixel only (the actor is not run there): BCE-with-logits vs y for the last
     network, MSE vs y otherwise; only transitions of that primitive train its critic;
   * actor loss ``alpha * log pi(a|s) - Q(s, a)`` with ``a ~ pi`` at ``actor_pixels`` random pixels of
     every state (plus the stored pixel), Q from the critic with its weights detached so the actor loss
     trains only the actor (and, through it, the Pixel Encoder);
   * automatic entropy coefficient per step network and primitive (SAC v2), target entropy -|a^phi|.

By default every transition trains every step network (paper: "we use all the recorded experiences for
updating the networks of all steps"); ``train_all_steps=False`` trains network t only on transitions
recorded at its own step.

Step-network index: ``t`` is 0-based, network ``min(t, H-1)`` acts at episode step t (H=2: Phi_0 at the
first step, Phi_1 afterwards). A receding-horizon caller that always wants one step of look-ahead passes 0.
"""

from __future__ import annotations

import contextlib
import copy
import math
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from picking.action_space import ACTION_DIMS, Primitive
from picking.perception import MASK_HEIGHT_THRESHOLD

from ..numerics import adam as _adam
from .configuration import HybridSACConfig
from .decision import Decision, decide
from .model import FCN, PRIMITIVES, HybridPolicyNetworks, encode_actions, primitive_name, squashed_gaussian
from .processing import augment

POLICY_FORMAT = "picking.hybrid_sac"
TRAINING_FORMAT = "picking.hybrid_sac.training"
VERSION = 1


class HybridSAC:
    """Networks, optimizers and update rule of the hybrid (discrete pixel + continuous parameters) SAC."""

    def __init__(self, config: HybridSACConfig | None = None):
        self.config = cfg = config or HybridSACConfig()
        self.device = torch.device(cfg.device)
        self.use_bf16 = cfg.resolved_bf16()
        with torch.random.fork_rng(devices=[]):  # seed the init without touching the global RNG
            torch.manual_seed(cfg.seed)
            self.networks = HybridPolicyNetworks(cfg)
        self.networks.to(self.device)
        if cfg.channels_last:
            self.networks.to(memory_format=torch.channels_last)
        self.target_networks = None
        if cfg.use_target_network:
            self.target_networks = copy.deepcopy(self.networks).requires_grad_(False)
        self.optimizer = _adam(self.networks.parameters(), cfg.lr)
        self.log_alpha = torch.full(
            (cfg.horizon, len(PRIMITIVES)), math.log(cfg.alpha_init), dtype=torch.float32, requires_grad=True
        )
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=cfg.alpha_lr)
        self.generator = torch.Generator().manual_seed(cfg.seed)  # update: rotations, pixels, actor noise
        self.act_generator = torch.Generator().manual_seed(cfg.seed + 1)  # act: parameter sampling
        self.num_updates = 0
        self._inference_copy: tuple[tuple, HybridPolicyNetworks] | None = None

    # ------------------------------------------------------------------ helpers
    @property
    def horizon(self) -> int:
        return self.config.horizon

    def alpha(self) -> torch.Tensor:
        """Entropy coefficients (H, 2), indexed [step network, primitive]."""
        return self.log_alpha.detach().exp()

    def epsilon(self, env_step: int) -> float:
        """Exploration probability of the heuristic policy at ``env_step`` (linear 0.9 -> 0.2 over 2000)."""
        return self.config.epsilon(env_step)

    def _autocast(self):
        """bf16 autocast for the training passes (inference uses :meth:`inference_networks`)."""
        if not self.use_bf16:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)

    def inference_networks(self, bf16: bool | None = None) -> HybridPolicyNetworks:
        """The networks to run without gradients: ``self.networks`` in fp32, or a copy with bf16 weights.

        The copy gives the same numbers as bf16 autocast, which casts every weight again on every call
        (about a fifth of a decision's time). It is rebuilt after every update and whenever a weight was
        written in place otherwise (a load), which the tensors' version counters tell.
        """
        enabled = self.use_bf16 if bf16 is None else bool(bf16)
        if not enabled:
            return self.networks
        params = list(self.networks.parameters())
        key = (id(self.networks), tuple(p._version for p in params), tuple(p.data_ptr() for p in params))
        if self._inference_copy is None or self._inference_copy[0] != key:
            networks = copy.deepcopy(self.networks).requires_grad_(False).eval()
            for p in networks.parameters():  # weights only: the input normalization buffers stay fp32
                p.data = p.data.to(torch.bfloat16)
            self._inference_copy = (key, networks)
        return self._inference_copy[1]

    def _heightmaps(self, x: Any) -> torch.Tensor:
        x = torch.as_tensor(np.asarray(x, dtype=np.float32) if not torch.is_tensor(x) else x).float()
        if x.dim() == 3:
            x = x.unsqueeze(0)
        if x.shape[1] != 4 and x.shape[-1] == 4:  # (B, H, W, 4) -> (B, 4, H, W)
            x = x.permute(0, 3, 1, 2)
        x = x.to(self.device)
        if self.config.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        return x

    # ------------------------------------------------------------------ inference
    @torch.no_grad()
    def predict_maps(self, heightmaps: Any, t: int = 0, bf16: bool | None = None, keep_embedding: bool = False,
                     pixels: np.ndarray | None = None, embeddings: dict | None = None,
                     ) -> dict[Primitive, dict[str, torch.Tensor]]:
        """Greedy maps for a batch (B, 4, H, W): per primitive ``action`` (B, |a|, H, W) in [-1, 1] and
        ``q`` (B, H, W) (success probability for the last step network, real value otherwise), float32;
        with ``keep_embedding`` also the pixel ``embedding`` (B, 64, H, W) in the network's precision.

        ``pixels`` (K, 2) (row, col): actor and critic run at those pixels only (the encoder on the whole
        map), and every map is NaN elsewhere; the values there are the whole maps'. ``embeddings``
        {Primitive: embedding} from an earlier call on the same heightmaps (``keep_embedding``): the
        encoders do not run again, e.g. for the whole maps after a call with ``pixels``."""
        x = self._heightmaps(heightmaps)
        k = self.networks.network_index(t)
        where = None if pixels is None else torch.as_tensor(np.asarray(pixels, np.int64).reshape(-1, 2))
        maps = self.inference_networks(bf16).q_maps(x, k, pixels=where, embeddings=embeddings)
        return {p: {name: v if name == "embedding" else v.float() for name, v in m.items()
                    if keep_embedding or name != "embedding"} for p, m in maps.items()}

    @torch.no_grad()
    def embedding(self, heightmaps: Any, primitive: Primitive, t: int, bf16: bool | None = None) -> torch.Tensor:
        """Step network ``t``'s embedding (B, C, H, W) of one primitive: its encoder alone, for
        :meth:`critic_values` where the other primitive's is not needed."""
        k = self.networks.network_index(t)
        primitive = Primitive(primitive)
        return self.inference_networks(bf16).embeddings(self._heightmaps(heightmaps), k, (primitive,))[primitive]

    @torch.no_grad()
    def critic_values(self, embedding: torch.Tensor, primitive: Primitive, t: int, pixels: np.ndarray,
                      params: np.ndarray, bf16: bool | None = None) -> np.ndarray:
        """Q (N,) of step network ``t`` for normalized ``params`` (N, |a|) at ``pixels`` (N, 2) of one
        heightmap's ``embedding`` (1, 64, H, W): the critic head alone, no encoder pass."""
        k = self.networks.network_index(t)
        fcn = self.inference_networks(bf16).fcn(k, primitive)
        embedding = embedding.to(fcn.critic.layers[0].weight.dtype)  # a bf16 embedding into fp32 heads
        raw = fcn.query(embedding, torch.as_tensor(np.asarray(pixels)[None], device=self.device),
                        torch.as_tensor(np.asarray(params, np.float32), device=self.device))
        return self.networks.q_value(k, raw).cpu().numpy()

    @torch.no_grad()
    def act(self, heightmap: Any, feasible_masks: Any = None, t: int = 0, greedy: bool = True,
            bf16: bool | None = None, maps: dict | None = None) -> Decision:
        """The decision for one heightmap (:func:`.decision.decide`): the primitive and pixel with the highest
        Q over both maps, pixels outside ``feasible_masks`` excluded, with that pixel's parameters."""
        return decide(self, heightmap, feasible_masks, t, greedy, bf16, maps)

    # ------------------------------------------------------------------ learning
    def _to_torch(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        out = {}
        for key in ("heightmap", "next_heightmap"):
            value = batch[key]
            out[key] = value.float() if torch.is_tensor(value) else torch.as_tensor(np.asarray(value, dtype=np.float32))
        out["primitive"] = torch.as_tensor(np.asarray(batch["primitive"])).long()
        out["pixel"] = torch.as_tensor(np.asarray(batch["pixel"])).long()
        out["params"] = torch.as_tensor(np.asarray(batch["params"], dtype=np.float32))
        out["reward"] = torch.as_tensor(np.asarray(batch["reward"], dtype=np.float32))
        b = out["reward"].shape[0]
        out["done"] = torch.as_tensor(np.asarray(batch.get("done", np.zeros(b)), dtype=bool))
        out["step"] = torch.as_tensor(np.asarray(batch.get("step", np.zeros(b)))).long()
        for key in ("demo", "effective"):
            out[key] = torch.as_tensor(np.asarray(batch.get(key, np.zeros(b)), dtype=bool))
        mask = batch.get("next_mask")
        out["next_mask"] = None if mask is None else torch.as_tensor(np.asarray(mask, dtype=bool))
        prior = float(batch.get("grasp_prior", np.nan))
        out["grasp_prior"] = prior
        return out

    def _prior_logit(self, prior: float) -> float:
        """log(p / (1 - p)): what a critic trained on 50/50 batches must add to its logit to predict the
        memory's odds (Elkan 2001); 0 without a usable prior or with ``prior_correction`` off."""
        if not self.config.prior_correction or not 0.0 < prior < 1.0:
            return 0.0
        return math.log(prior / (1.0 - prior))

    def _draw_pixels(self, weights: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """k pixels (B, k, 2) per row of ``weights`` (B, H, W) >= 0, drawn with replacement in proportion to
        them (uniformly where a row is all zero), and whether the row had any weight (B,)."""
        b, h, w = weights.shape
        flat = weights.reshape(b, h * w).float().cpu()
        some = flat.sum(1) > 0
        flat = torch.where(some[:, None], flat, torch.ones_like(flat))
        index = torch.multinomial(flat, k, replacement=True, generator=self.generator)
        return torch.stack([index // w, index % w], dim=-1), some

    @torch.no_grad()
    def max_next_q(self, next_heightmap: torch.Tensor, t: int, next_mask: torch.Tensor | None = None,
                   prior: float = math.nan) -> torch.Tensor:
        """max over primitives and feasible pixels of step network t's greedy Q on s' (B,); 0 if none feasible.

        With ``bootstrap_pixels`` = K (ours) the heads run only at K pixels drawn from each state's mask (the
        object pixels the decision would rank first), a fixed shape per update; otherwise at every pixel,
        infeasible ones masked afterwards (compacting to the feasible pixels gave a new tensor shape each
        update, and oneDNN's bf16 kernel cache grew without bound). The last step network's logits get the
        balanced-sampling prior correction; its shift critic counts as 0 unless ``train_last_shift``.
        """
        cfg = self.config
        nets = self.target_networks if self.target_networks is not None else self.networks
        x = self._heightmaps(next_heightmap)
        b, _, h, w = x.shape
        best = torch.full((b,), -math.inf)
        k = cfg.bootstrap_pixels
        offset = self._prior_logit(prior) if nets.is_last(t) else 0.0
        with self._autocast():
            for p in PRIMITIVES:
                if nets.is_last(t) and p == Primitive.SHIFT and not cfg.train_last_shift:
                    continue  # Q = 0, never above a grasp's probability
                fcn = nets.fcn(t, p)
                embedding = fcn.embed(x)
                pixels = None  # every pixel
                if k is not None:
                    weights = next_mask[:, int(p)] if next_mask is not None else torch.ones((b, h, w))
                    pixels, some = self._draw_pixels(weights, k)
                    pixels = pixels.to(self.device)
                raw = fcn.heads(embedding, pixels)["q"].reshape(-1)  # (B*K,) or (B*H*W,), at tanh(mean)
                raw = raw.float().cpu() + offset
                q = nets.q_value(t, raw).view(b, -1)
                if k is not None:
                    q = q.masked_fill(~some[:, None], -math.inf)
                elif next_mask is not None:
                    q = q.masked_fill(~next_mask[:, int(p)].reshape(b, h * w).cpu(), -math.inf)
                best = torch.maximum(best, q.max(dim=1).values)
        return torch.where(torch.isfinite(best), best, torch.zeros_like(best))

    def targets(self, batch: dict[str, torch.Tensor]) -> dict[int, torch.Tensor]:
        """Critic targets y_t (B,) per step network: r for t = H-1, r + gamma (1-done) max Q_{t+1}(s') else."""
        reward, done = batch["reward"], batch["done"].float()
        ys = {}
        for t in range(self.horizon):
            if self.networks.is_last(t):
                ys[t] = reward.clone()
            else:
                ys[t] = reward + self.config.gamma * (1.0 - done) * self.max_next_q(
                    batch["next_heightmap"], t + 1, batch["next_mask"], batch.get("grasp_prior", math.nan))
        return ys

    def _actor_pixels(self, pixel: torch.Tensor, shape: tuple[int, int],
                      heightmap: torch.Tensor | None = None) -> torch.Tensor | None:
        """(B, K, 2) pixels for the actor loss: the stored pixel plus K-1 others, drawn from the objects with
        ``actor_on_objects`` (else, or where a state shows none, uniformly); None = all pixels."""
        k = self.config.actor_pixels
        if k is None:
            return None
        b = pixel.shape[0]
        if self.config.actor_on_objects and heightmap is not None and k > 1:
            height = heightmap[:, 3].float().cpu()
            floor = height.flatten(1).median(dim=1).values.view(b, 1, 1)  # most of a bin is bare floor
            objects = (height > floor + MASK_HEIGHT_THRESHOLD).float()[:, None]
            grow = self.config.object_margin_cells
            objects = F.max_pool2d(objects, 2 * grow + 1, stride=1, padding=grow)[:, 0] if grow > 0 else objects[:, 0]
            drawn, _ = self._draw_pixels(objects, k - 1)
            return torch.cat([pixel[:, None, :], drawn], dim=1)
        rows = torch.randint(0, shape[0], (b, max(k - 1, 0)), generator=self.generator)
        cols = torch.randint(0, shape[1], (b, max(k - 1, 0)), generator=self.generator)
        return torch.cat([pixel[:, None, :], torch.stack([rows, cols], dim=-1)], dim=1)

    def _fcn_losses(
        self, t: int, primitive: Primitive, fcn: FCN, batch: dict[str, torch.Tensor], y: torch.Tensor, train: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, float], torch.Tensor | None]:
        """Critic + actor loss of one FCN; also the actor's log-probs (detached) for the alpha loss."""
        cfg, last = self.config, self.networks.is_last(t)
        if last and primitive == Primitive.SHIFT and not cfg.train_last_shift:
            return torch.zeros((), device=self.device), {}, None  # its Q is 0 by definition (see max_next_q)
        if cfg.own_states_only:  # ours: only this primitive's transitions (its critic's data) reach this FCN
            rows = torch.nonzero((batch["primitive"] == int(primitive)) & train)[:, 0]
            if len(rows) == 0:
                return torch.zeros((), device=self.device), {}, None
            batch = {"heightmap": batch["heightmap"][rows.to(batch["heightmap"].device)],
                     **{k: batch[k][rows] for k in ("pixel", "params", "primitive", "reward", "demo", "effective")}}
            y, train = y[rows], train[rows]
        heightmap = self._heightmaps(batch["heightmap"])
        shape = tuple(heightmap.shape[-2:])
        d = ACTION_DIMS[primitive]
        alpha = self.alpha()[t, int(primitive)].to(self.device)
        metrics: dict[str, float] = {}
        with self._autocast():
            embedding = fcn.embed(heightmap)
            # critic: only at the stored pixel, only for transitions of this primitive
            sel = (batch["primitive"] == int(primitive)) & train
            critic_loss = torch.zeros((), device=self.device)
            if bool(sel.any()):
                sel_d = sel.to(self.device)
                raw = fcn.query(embedding[sel_d], batch["pixel"].to(self.device)[sel_d],
                                batch["params"][sel, :d].to(self.device)).float()
                target = y[sel].to(self.device)
                if last:
                    critic_loss = F.binary_cross_entropy_with_logits(raw, target)
                    metrics["q"] = float(torch.sigmoid(raw.detach()).mean())
                else:
                    critic_loss = F.mse_loss(raw, target)
                    metrics["q"] = float(raw.detach().mean())
                metrics["critic_loss"] = float(critic_loss.detach())
            # actor: a ~ pi at sampled pixels of every (trained) state; critic weights detached
            actor_loss = torch.zeros((), device=self.device)
            log_prob = None
            states = train.to(self.device)
            if bool(states.any()):
                pixels = self._actor_pixels(batch["pixel"], shape, heightmap)
                emb = embedding[states]
                if pixels is None:  # every pixel
                    h, w = shape
                    rows, cols = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
                    pixels = torch.stack([rows.reshape(-1), cols.reshape(-1)], -1).expand(len(states), h * w, 2)
                pixels = pixels[states.cpu()].to(self.device)
                points = FCN.gather(emb, pixels)
                mean, log_std = fcn.actor_points(points if cfg.actor_updates_encoder else points.detach())
                action, log_prob = squashed_gaussian(mean, log_std, False, self.generator)
                q_pi = self.networks.q_value(t, fcn.query(emb, pixels, action, detach_params=True,
                                                          detach_embedding=True))
                actor_loss = (alpha * log_prob - q_pi).mean()
                bc = self._bc_loss(fcn, primitive, embedding, batch, states)
                if bc is not None:
                    actor_loss = actor_loss + bc
                    metrics["bc_loss"] = float(bc.detach())
                metrics["actor_loss"] = float(actor_loss.detach())
                metrics["entropy"] = float(-log_prob.detach().mean())
                log_prob = log_prob.detach()
        return critic_loss + actor_loss, metrics, log_prob

    def _bc_loss(self, fcn: FCN, primitive: Primitive, embedding: torch.Tensor, batch: dict[str, torch.Tensor],
                 states: torch.Tensor) -> torch.Tensor | None:
        """Behaviour cloning (ours, ``bc_weight``): the grasp actor's mean at the stored pixel of the heuristic's
        successful grasps (``bc_shifts``: also the shift actor's at its shifts that moved objects) pulled toward
        the stored parameters, squared distance in the periodic code, weight bc_weight decaying over bc_updates."""
        cfg = self.config
        weight = cfg.bc_weight * max(0.0, 1.0 - self.num_updates / max(cfg.bc_updates, 1))
        if weight <= 0.0 or (primitive != Primitive.GRASP and not cfg.bc_shifts):
            return None
        good = batch["reward"] > 0.5 if primitive == Primitive.GRASP else batch["effective"]
        rows = states.cpu() & batch["demo"] & (batch["primitive"] == int(primitive)) & good
        if not bool(rows.any()):
            return None
        d = ACTION_DIMS[primitive]
        points = FCN.gather(embedding[rows.to(self.device)], batch["pixel"][rows].to(self.device))
        mean, _ = fcn.actor_points(points if cfg.actor_updates_encoder else points.detach())
        ours = encode_actions(primitive, torch.tanh(mean), "periodic")
        theirs = encode_actions(primitive, batch["params"][rows, :d].to(self.device), "periodic")
        return weight * ((ours.float() - theirs.float()) ** 2).sum(-1).mean()

    def update(self, batch: dict[str, Any]) -> dict[str, float]:
        """One gradient step on a mini-batch from :meth:`ReplayMemory.sample`; returns scalar metrics.

        Keys: ``heightmap`` (B,4,H,W), ``next_heightmap``, ``primitive`` (B,), ``pixel`` (B,2) (row, col),
        ``params`` (B, >=|a|) normalized, ``reward`` (B,), ``done`` (B,), ``step`` (B,), ``next_mask``
        (B,2,H,W) bool or absent.
        """
        cfg = self.config
        self.networks.train()
        batch = self._to_torch(batch)
        batch = augment(batch, self.generator, cfg)  # rotations (paper), colours (ours)
        batch["heightmap"] = self._heightmaps(batch["heightmap"])
        ys = self.targets(batch)

        self.optimizer.zero_grad(set_to_none=True)
        metrics: dict[str, float] = {}
        alpha_loss = torch.zeros(())
        for t in range(self.horizon):
            if cfg.train_all_steps:
                train = torch.ones_like(batch["done"])
            else:
                train = torch.clamp(batch["step"], max=self.horizon - 1) == t
            metrics[f"target_mean/t{t}"] = float(ys[t].mean())
            for p in PRIMITIVES:
                fcn = self.networks.fcn(t, p)
                loss, m, log_prob = self._fcn_losses(t, p, fcn, batch, ys[t], train)
                if loss.requires_grad:
                    loss.backward()
                if cfg.grad_clip_norm is not None:
                    torch.nn.utils.clip_grad_norm_(fcn.parameters(), cfg.grad_clip_norm)
                if log_prob is not None and cfg.autotune_alpha:
                    entropy_gap = (log_prob.float().cpu() + cfg.target_entropy(p)).mean()
                    alpha_loss = alpha_loss - self.log_alpha[t, int(p)].exp() * entropy_gap
                name = primitive_name(p)
                for key, value in m.items():
                    metrics[f"{key}/t{t}/{name}"] = value
                metrics[f"alpha/t{t}/{name}"] = float(self.alpha()[t, int(p)])
        self.optimizer.step()
        self._inference_copy = None  # fused Adam writes the weights without bumping their version counters
        if cfg.autotune_alpha and alpha_loss.requires_grad:
            self.alpha_optimizer.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_optimizer.step()
            metrics["alpha_loss"] = float(alpha_loss.detach())
        if self.target_networks is not None:
            with torch.no_grad():
                for tp, p in zip(self.target_networks.parameters(), self.networks.parameters()):
                    tp.lerp_(p, cfg.target_tau)
        self.num_updates += 1
        metrics["num_updates"] = float(self.num_updates)
        return metrics

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume training bit-for-bit (weights_only-loadable)."""
        return {
            "config": self.config.to_dict(),
            "networks": self.networks.state_dict(),
            "target_networks": None if self.target_networks is None else self.target_networks.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "act_generator": self.act_generator.get_state(),
            "num_updates": int(self.num_updates),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.networks.load_state_dict(state["networks"])
        if self.target_networks is not None:
            if state.get("target_networks") is not None:
                self.target_networks.load_state_dict(state["target_networks"])
            else:
                self.target_networks.load_state_dict(self.networks.state_dict())
        self.optimizer.load_state_dict(state["optimizer"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
        self.generator.set_state(state["generator"])
        self.act_generator.set_state(state["act_generator"])
        self.num_updates = int(state["num_updates"])
