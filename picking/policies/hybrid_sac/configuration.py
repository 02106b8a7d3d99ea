"""Every hyperparameter of the hybrid SAC policy (Feldman et al., ICRA 2022), in one dataclass.

Defaults follow the paper's appendix "Training setting" where it gives a value; the other fields are
choices of this reproduction and say so in their comment.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from picking.action_space import ACTION_DIMS, HEIGHTMAP_SHAPE, Primitive
from picking.policies.numerics import bf16_supported, config_from_dict, linear_schedule
from picking.typed_yaml import check_fields, spec


@dataclasses.dataclass
class DecisionConfig:
    """The fields a greedy decision reads and nothing the networks learned (all ours; the paper's choice of
    each is in ``PAPER``). ``picking-cli eval`` and ``run`` set them on a policy file with ``--set
    policy.FIELD=VALUE`` and ``--decisions`` (``DECISION_MODES``), ``train`` with the same ``--set``; the
    learner's config extends this class, so a policy file stores them with the rest of its config."""

    act_on_objects: bool = spec(True)  # rank pixels of the change-detection mask first (the paper: exploration only)
    object_margin_cells: int = spec(1, low=0, high=20)  # cells the mask is grown by for that ranking
    critic_search: bool = spec(True)  # greedy decisions also score a fixed grid of parameters with the critic
    shift_grid_rolls: bool = spec(True)  # ours: the critic search's shift grid also rolls the hand (search.py;
    #                                 False in files saved before 2026-12-24 and in PAPER; docs/decisions.md)
    actor_proposals: bool = spec(True)  # the critic search scores the actor's own parameters beside the grid; False
    #                               (ours): the grid alone (networks-only cells: grasps at the actor's own held
    #                               17 % randomized / 3 % close to the walls, the grid's 81 % / 48 %)
    search_fp32: bool = spec(True)  # ours: the critic search scores in fp32 (bf16 spacing tied most yaws); ties at random
    tabu: bool = spec(True)  # ours: after an action that changed nothing near it, the episode's next decisions avoid
    #                    that pixel neighbourhood with similar parameters until the scene there changes
    failed_pose_memory: bool = spec(True)  # ours: poses like a failed action's (seen in the mask) within 3 cm of it go to
    #                                  the end of the critic search for the rest of the episode (grasps: closing
    #                                  axis within 20 deg, tilt within ~11 deg; shifts: push within 30 deg), so
    #                                  other parameters and the other primitive are tried first; False: the tabu only
    heuristic_when_stuck: bool = spec(True)  # ours: when no candidate on the objects passes the checks (an object in a
    #                                    corner), the heuristic's wall and corner searches choose; False: the
    #                                    actor's action at the best feasible pixel, usually bare floor
    heuristic_after_samples: bool = spec(True)  # ours, with heuristic_when_stuck: the heuristic chooses only when the
    #                                      networks' sampled search (stuck_samples) finds nothing either; False:
    #                                      before that search (files saved before 2026-12-23)
    stuck_samples: int = spec(4000, low=0, high=20000)  # ours: when nothing on the objects passes the critic search
    #                          and no heuristic takes over, this many uniformly sampled parameter sets per primitive
    #                          at object pixels, ranked by the critic (the networks' own corner search); 0: none;
    #                          800 until 2026-12-24 (4000: +9 completion close to the walls, docs/learner.md)
    stuck_rounds: int = spec(1, low=1, high=20)  # ours, measured, not kept: rounds of that search, each with fresh
    #                          draws, before the unchecked answer (which the env refuses); 4 raised clearance and
    #                          completion in 11 of 12 table cells (close to the walls, shipped: +7 completions) but
    #                          decisions past the 60 ms median on this CPU (docs/decisions.md); 1: one round
    stuck_rounds_need_feasible: bool = spec(False)  # ours, measured, not kept: a later round runs only if the last
    #                          one's draws passed the batch check somewhere (cheaper where none fit, but close to
    #                          the walls it lost half of four rounds' clearance gain: fresh draws there do fit
    #                          often enough, docs/decisions.md); False: every round runs
    stuck_draws: str = spec("uniform", choices=("uniform", "actor", "mixed", "leaning"))  # ours: that search's
    #                          parameter sets uniform in [-1, 1] (as the wall census samples), from the actor's
    #                          Gaussian at each pixel (the demonstrations' poses, with its spread), or half and half
    #                          (not kept: on two files the sign of the change differed); "leaning": half of those
    #                          near a wall along it and tilted away (search.leaning_draws, docs/decisions.md)
    batch_half_turn: bool = spec(False)  # ours: the searches' batch check also passes a pose whose hand clears only
    #                          turned half a turn about the tool axis (the camera on the other side), as the exact
    #                          check allows (Validator.batch_feasible); False: the plan's branch alone (files saved
    #                          before 2026-12-25, PAPER, the heuristic and the baseline)
    stuck_shifts_first: bool = spec(True)  # ours: in that search the sampled shifts go first and the sampled grasps
    #                                  only when no shift passes (14 % of its grasps held close to the walls);
    #                                  False: the critic orders both primitives
    search_after_samples: bool = spec(False)  # True: when that search finds nothing either, the feasibility masks
    #                                   over the whole map and the orientation search still run (they found 3
    #                                   feasible of 777 in two 100-episode networks-only cells, at 40-50 % of
    #                                   the decision time; files saved before 2026-12-23); ours, False: the
    #                                   actor's action there, unchecked (the env refuses it; policy.py)
    stuck_grasp_floor: float = spec(0.0, low=0.0, high=1.0)  # ours: the stuck search runs a sampled grasp only if Phi_1
    #                          gives it at least this (not with grasps only); below it the decision goes on as if none
    #                          passed (close to the walls 2 of 75 grasps below 0.1 held, seeds 7000-7024); 0: any
    #                          (the paper); the networks mode (since 2026-12-24, fourth sitting) and default.pt (its
    #                          fifth) set 0.1 (docs/decisions.md)
    heuristic_grasp_floor: bool = spec(False)  # ours: with heuristic_when_stuck, stuck_grasp_floor also holds for the
    #                          heuristic's grasp when stuck (it runs only if Phi_1 gives it at least the floor; such
    #                          grasps held 0 of 27 in four table cells); False: the heuristic's answer runs as it
    #                          is; default.pt sets it since 2026-12-24, sixth sitting (docs/decisions.md)
    shift_lookahead: float = spec(0.0, low=0.0, high=1.0)  # ours, not kept: the sampled search ranks its shifts by how
    #                          much Phi_1's best grasp on the object a shift moves rises on the heightmap it is
    #                          predicted to leave (lookahead.py), and near_shifts runs only those that raise it by
    #                          at least this; 0: Phi_0 ranks them (the lookahead cost the networks 5-7 completions
    #                          close to the walls, docs/decisions.md)
    # ours: in the critic search, grasps whose success probability by the last step network (Phi_1, BCE-trained
    # on whether a grasp held) is below this go after likelier grasps (and after shifts with
    # unlikely_grasps_after "shifts"); Phi_0 (or grasp_ranking's critic) ranks within each group. 0: no groups (the paper).
    # How the floor was chosen: docs/learner.md.
    grasp_success_floor: float = spec(0.25, low=0.0, high=1.0)
    # ours: what ranks the grasp candidates within each of those groups. "phi1": Phi_1's success probability
    # (it tells grasps that hold from those that do not far better than Phi_0, docs/decisions.md); Phi_0 still
    # chooses between grasping and shifting. "phi0": Phi_0 ranks (the paper). Files saved before 2026-12-24
    # (eighth sitting) hold "phi0"; the networks mode sets "phi1" since then.
    grasp_ranking: str = spec("phi1", choices=("phi0", "phi1"))
    # ours, with grasp_success_floor: "heuristic": after likelier grasps, and when the chosen grasp is still
    # unlikely the heuristic decides, if its action passes the exact check; "grasps": after likelier grasps
    # only, the primitive chosen by Phi_0 as before; "shifts": after every shift too, one shift at a time;
    # "near_shifts": as "grasps", and when the chosen grasp is still unlikely the networks' sampled search
    # (stuck_samples) for a shift at object pixels near it goes first, one shift at a time
    unlikely_grasps_after: str = spec("heuristic", choices=("heuristic", "grasps", "shifts", "near_shifts"))
    # ours: after this many failed actions in a row (seen in the mask: a grasp that removed nothing, a shift
    # that moved nothing) every other decision is the heuristic's; 0: never (the paper, and the default)
    heuristic_after_failures: int = spec(0, low=0, high=1000)
    heuristic_candidates: bool = spec(True)  # ours: the critic search also scores the heuristic's candidate poses (its
    #                                    grasp and shift searches per object, unchecked), so the critic ranks
    #                                    poses that fit the objects and walls; False: the actor and the grid only

    def __post_init__(self) -> None:
        check_fields(self)  # the rules declared with the fields (spec)


@dataclasses.dataclass
class HybridSACConfig(DecisionConfig):
    # --- optimisation (paper appendix "Training setting") ---
    lr: float = 1e-4  # Adam learning rate of every network (encoder, bridges, actor, critic)
    alpha_lr: float = 1e-3  # Adam learning rate of log(alpha) (ours; paper 1e-4, which barely moved alpha in 4,000 updates)
    batch_size: int = spec(16, low=1)  # mini-batch size of one update
    gamma: float = 0.99  # discount factor of the t < H Bellman target
    horizon: int = 2  # H: number of step networks Phi_0 .. Phi_{H-1}; the last one is BCE-trained
    alpha_init: float = 0.01  # initial entropy coefficient alpha (one per step network and primitive)
    autotune_alpha: bool = True  # learn alpha towards the target entropy (SAC v2); False keeps alpha_init
    target_entropy_grasp: float | None = None  # target entropy of the grasp actor; None -> -|a^g| = -3
    target_entropy_shift: float | None = None  # target entropy of the shift actor; None -> -|a^s| = -5
    grad_clip_norm: float | None = None  # clip each network's gradient norm (ours; the paper does not clip)
    bc_weight: float = 0.0  # ours, off by default: weight of a behaviour-cloning term in the grasp actor's loss,
    #                         the actor's mean at the stored pixel pulled toward the heuristic's successful
    #                         grasps (squared distance in the critic's periodic code); 0: none (the paper)
    bc_updates: int = 2000  # updates over which bc_weight decays linearly to 0 ("early in training")
    bc_shifts: bool = False  # ours: with bc_weight, the shift actor is also pulled toward the heuristic's shifts
    #                          that moved the objects (feasible parameters where the walls leave few); False: grasps only
    # --- exploration (paper appendix): epsilon-greedy between the heuristic policy and this policy ---
    epsilon_start: float = 0.9  # probability of a heuristic exploration step at env step 0
    epsilon_end: float = 0.2  # probability reached after epsilon_decay_steps and kept afterwards
    epsilon_decay_steps: int = 2000  # env steps of the linear decay
    # --- learner details (ours where the paper is silent) ---
    train_all_steps: bool = True  # paper: every transition trains every step network; False: only its own t
    actor_pixels: int | None = 64  # pixels per state where the actor loss is taken (None: all pixels)
    actor_on_objects: bool = True  # ours: those pixels are drawn from the objects (height > mask threshold, grown
    #                                by object_margin_cells); False: uniform over the grid (~90 % bare floor)
    actor_updates_encoder: bool = False  # ours: the actor head trains on detached features; paper (True): its loss
    #                                      also trains the Pixel Encoder (a third of an update's time)
    own_states_only: bool = True  # ours: each primitive's FCN runs (critic and actor) on the batch's transitions of
    #                               that primitive only, half the encoder passes; paper: the actor on every state
    bootstrap_pixels: int | None = 256  # ours: max Q_{t+1}(s') over this many pixels drawn from s''s stored mask
    #                                     (object pixels), heads run there only; None: all pixels, masked
    prior_correction: bool = True  # ours: the BCE critic trained on 50/50 grasp batches predicts odds inflated by
    #                                (1 - p) / p (p: the memory's grasp success rate); its logit gets log(p / (1 - p))
    #                                added where its value is a bootstrap target
    train_last_shift: bool = False  # ours: the last step network's shift critic has the fixed target r = 0 (a
    #                                 shift grasps nothing): not trained, its Q is 0. Paper: trained like the others
    use_target_network: bool = False  # bootstrap Q_{t+1} from a Polyak-averaged copy instead of the live net
    target_tau: float = 0.005  # Polyak rate of the target copy when use_target_network
    log_std_min: float = -5.0  # clamp of the actor's log standard deviation (pre-tanh)
    log_std_max: float = 2.0  # clamp of the actor's log standard deviation (pre-tanh)
    # --- network size (paper appendix "Network setting": 64 and 256) ---
    encoder_width: int = spec(64, low=8, high=256)  # channels of the Pixel Encoder's first level and of its
    #                                                 embedding (levels: w, 2w, 4w, 2w, w); paper 64
    head_channels: int = spec(256, low=16, high=1024)  # hidden channels of the actor's and critic's per-pixel
    #                                                    layers; paper 256
    # --- critic input (ours; the paper: normalized + concat) ---
    action_encoding: str = "periodic"  # "normalized" (paper) or "periodic": yaw as (cos 2 yaw, sin 2 yaw), tilts as vectors
    critic_fusion: str = "product"  # "concat" (paper) or "product": critic input (state, state * action features)
    steered_critic: bool = True  # ours: the critic also reads the embedding at 27 points laid out in the gripper's
    #                               frame (turned by the action's yaw) around the pixel: 9 across the fingers'
    #                               closing axis (+-4 cm) x 3 along the hand; paper: the pixel only
    steered_channels: int = 8  # ours: channels of the embedding's projection that the steered critic samples
    steered_reach: int = 2  # ours: cells along the hand's long axis either side of the pixel (points every 2 cells)
    orientation_features: bool = True  # ours: the embedding also carries the height's local orientation (structure
    #                                    tensor, doubled angle) at each pixel; paper: the encoder's 64 channels only
    # --- exploration of the learner (ours where the paper is silent) ---
    validate_exploration: bool = True  # sampled parameters go through the checks before they run (paper: infeasible
    #                                    attempts are discarded); False: masks for the mean only, the sample unchecked
    exploration_pixels: int = 3  # best-ranked pixels per decision where the actor's Gaussian is sampled
    exploration_samples: int = 4  # samples per pixel; the first that passes the batch and exact checks runs,
    #                               else the greedy search (validated) decides
    # --- replay memory and mini-batches ---
    replay_capacity: int = 10000  # transitions kept (ring buffer); ~48 KB each at 60x80
    balanced_sampling: bool = True  # paper: half successes (reward 1), half failures when both exist
    balance_per_primitive: bool = True  # ours: each primitive its own balanced share of the batch (grasps by
    #                                     success, shifts by whether they moved the objects); False: the paper's
    shift_share: float = 0.25  # ours: share of a batch given to shifts when balance_per_primitive
    rotation_augmentation: bool = True  # paper: rotate s_t, s_{t+1} and the action's angles by a random angle
    rotation_tries: int = 8  # draws of a random angle until the action pixel stays on the grid, else angle 0
    rotation_interpolation: str = "nearest"  # grid_sample mode for rotated heightmaps: "nearest" or "bilinear"
    color_augmentation: bool = True  # ours: turn each transition's colours by a random hue, saturation and
    #                                  brightness (processing.jitter_colors), so objects of other colours are
    #                                  still objects; paper: colours as rendered
    # --- input normalisation inside the model (heightmap channels: R, G, B in [0, 1], height in m) ---
    heightmap_shape: tuple[int, int] = HEIGHTMAP_SHAPE  # (rows, cols) of the heightmap grid
    rgb_mean: float = 0.5  # subtracted from the colour channels
    rgb_std: float = 0.25  # colour channels are divided by this after the mean is removed
    height_offset: float = 0.0  # m, subtracted from the height channel
    height_scale: float = 0.05  # m, height channel is divided by this after the offset is removed
    # --- numerics and reproducibility ---
    use_bf16: bool | None = None  # bf16 inference (a bf16 weight copy) and updates (autocast); None: if the CPU has it
    channels_last: bool = True  # keep conv weights and activations in channels_last memory format
    device: str = "cpu"  # torch device of the networks
    seed: int = 0  # seeds network init and the learner's generator (action sampling, pixels, rotations)

    def __post_init__(self) -> None:
        check_fields(self)  # the rules declared with the fields (spec)
        self.heightmap_shape = tuple(int(v) for v in self.heightmap_shape)
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if not 0.0 <= self.shift_share < 1.0:
            raise ValueError(f"shift_share must lie in [0, 1), got {self.shift_share}")
        if self.action_encoding not in ("normalized", "periodic"):
            raise ValueError(f"action_encoding must be 'normalized' or 'periodic', got {self.action_encoding!r}")
        if self.critic_fusion not in ("concat", "product"):
            raise ValueError(f"critic_fusion must be 'concat' or 'product', got {self.critic_fusion!r}")
        if self.rotation_interpolation not in ("nearest", "bilinear"):
            raise ValueError(f"rotation_interpolation must be 'nearest' or 'bilinear', got {self.rotation_interpolation!r}")

    def target_entropy(self, primitive: Primitive) -> float:
        """Target entropy of one primitive's actor (default -|a^phi|)."""
        value = self.target_entropy_grasp if Primitive(primitive) == Primitive.GRASP else self.target_entropy_shift
        return float(-ACTION_DIMS[Primitive(primitive)]) if value is None else float(value)

    def epsilon(self, env_step: int) -> float:
        """Linear epsilon schedule: epsilon_start -> epsilon_end over epsilon_decay_steps env steps."""
        return linear_schedule(env_step, self.epsilon_start, self.epsilon_end, self.epsilon_decay_steps)

    def resolved_bf16(self) -> bool:
        """use_bf16 with None resolved against the hardware."""
        return bf16_supported() if self.use_bf16 is None else bool(self.use_bf16)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HybridSACConfig:
        """From a saved dict; fields a file predates take the value the code had then (``LEGACY``)."""
        return config_from_dict(cls, {**LEGACY, **data})


def network_size(text: str) -> dict[str, int]:
    """``"32x128"`` -> ``{"encoder_width": 32, "head_channels": 128}`` (benchmarks' ``WxH``; the paper's is
    64x256). ValueError for anything else."""
    try:
        width, heads = (int(v) for v in text.strip().lower().split("x"))
    except ValueError:
        raise ValueError(f"{text!r} is not WIDTHxHEADS, e.g. 32x128 (the paper's: 64x256)") from None
    return {"encoder_width": width, "head_channels": heads}


# The paper's choice for every field where ours departs from it (the README's ablation switches them one
# by one): ``HybridSACConfig(**PAPER)`` is the paper's learner with our decision rule's older form.
PAPER: dict[str, Any] = {
    "alpha_lr": 1e-4, "actor_updates_encoder": True, "action_encoding": "normalized", "critic_fusion": "concat",
    "actor_on_objects": False, "bootstrap_pixels": None, "prior_correction": False, "train_last_shift": True,
    "balance_per_primitive": False, "search_fp32": False, "tabu": False, "validate_exploration": False,
    "own_states_only": False, "orientation_features": False,
    "steered_critic": False, "heuristic_candidates": False, "failed_pose_memory": False,
    "heuristic_when_stuck": False, "grasp_success_floor": 0.0, "stuck_samples": 0, "stuck_shifts_first": False,
    "stuck_grasp_floor": 0.0, "heuristic_grasp_floor": False, "shift_lookahead": 0.0,
    "search_after_samples": True, "heuristic_after_samples": False, "color_augmentation": False,
    "shift_grid_rolls": False, "stuck_rounds": 1, "grasp_ranking": "phi0", "batch_half_turn": False,
    "stuck_rounds_need_feasible": False,
}
# What a field meant before it existed: files saved by older code hold the paper's choices there, except
# the decision rule's fixes (fp32 search, tabu, heuristic candidates, failed-pose memory, the heuristic when
# stuck, the grasp success floor, the sampled search when stuck), which need no retraining and apply to older
# policies too. Files saved before 2026-12-23 keep the stuck decisions' older fallback and order
# (search_after_samples, heuristic_after_samples), and files saved before 2026-12-24 the upright shift grid
# (shift_grid_rolls), so the cells measured on them stand.
DECISION_FIXES = ("search_fp32", "tabu", "heuristic_candidates", "failed_pose_memory", "heuristic_when_stuck",
                  "grasp_success_floor", "unlikely_grasps_after", "stuck_samples",
                  "stuck_shifts_first")
LEGACY: dict[str, Any] = {k: v for k, v in PAPER.items() if k not in DECISION_FIXES}

# The fields that shape a greedy decision (DecisionConfig's): ``picking-cli eval`` and ``run`` may set them
# on a policy file (``--set policy.FIELD=VALUE``, ``--decisions``) without copying it.
DECISION_FIELDS = tuple(f.name for f in dataclasses.fields(DecisionConfig))
# ``--decisions``: "shipped" is the file's own; "networks" takes nothing from the heuristic (no handoff, no
# heuristic pose) and keeps the rules that do not consult it (object ranking, critic search, tabu, failed-pose
# memory, the floor's ordering, and in place of the heuristic for an unlikely grasp the networks' own shift
# near it: "near_shifts", since 2026-12-24; "grasps" before, docs/decisions.md; Phi_1's grasp ranking since its
# eighth sitting); "paper" is the paper's
# inference: argmax over the Q-maps of the pixels that pass the feasibility check, the actor's parameters
# there (paper, Inference).
DECISION_MODES: dict[str, dict[str, Any]] = {
    "shipped": {},
    "networks": {"heuristic_when_stuck": False, "unlikely_grasps_after": "near_shifts", "heuristic_candidates": False,
                 "heuristic_after_failures": 0, "stuck_grasp_floor": 0.1, "grasp_ranking": "phi1"},
    "paper": {**{k: PAPER[k] for k in DECISION_FIELDS if k in PAPER}, "act_on_objects": False, "critic_search": False,
              "heuristic_after_failures": 0, "unlikely_grasps_after": "grasps"},
}
