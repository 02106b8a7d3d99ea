# The paper's learner and decisions wherever ours departs (HybridSACConfig, configuration.PAPER):
#   picking-cli train --config configs/paper.yaml --out runs/paper
scene: train
algo: hybrid_sac
policy:
  alpha_lr: 0.0001
  actor_updates_encoder: true
  action_encoding: normalized
  critic_fusion: concat
  actor_on_objects: false
  bootstrap_pixels: null
  prior_correction: false
  train_last_shift: true
  balance_per_primitive: false
  search_fp32: false
  tabu: false
  validate_exploration: false
  own_states_only: false
  orientation_features: false
  steered_critic: false
  heuristic_candidates: false
  failed_pose_memory: false
  heuristic_when_stuck: false
  grasp_success_floor: 0.0
  stuck_samples: 0
  stuck_shifts_first: false
  color_augmentation: false
  search_after_samples: true
  heuristic_after_samples: false
  shift_grid_rolls: false
  grasp_ranking: phi0
