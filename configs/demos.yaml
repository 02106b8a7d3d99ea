# Ours: learn from the heuristic's demonstrations, then online (issue "the networks decide"):
#   picking-cli train --config configs/demos.yaml --out runs/demos
# 1. 22,000 env steps of the heuristic alone on the training mix (both cores, no learner in the loop),
# 2. 2,500 updates on them alone (critics on their outcomes; the actors cloned toward the grasps that held and
#    the shifts that moved the objects),
# 3. 8,000 online env steps of hybrid SAC with two workers, half of every batch still from the demonstrations.
# 30,000 env steps in all. Networks of 32 x 128 channels (0.28x the paper's FLOPs per decision).
scene: train_mix
algo: hybrid_sac
demo_steps: 22000
demo_workers: 2
pretrain_updates: 2500
demo_share: 0.5
steps: 8000
workers: 2
updates_per_step: 0.25
learner_threads: 2
max_minutes: 180
policy:
  encoder_width: 32
  head_channels: 128
  bc_weight: 1.0
  bc_updates: 4000
  bc_shifts: true
  epsilon_start: 0.3
  epsilon_end: 0.1
  epsilon_decay_steps: 4000
