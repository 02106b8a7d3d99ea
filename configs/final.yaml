# Demonstrations, pretraining and online hybrid SAC (ours; issue "the networks decide"), one command from
# scratch in at most 3 h here; its run of 2026-12-23 is models/policies/demos-online.pt, measured below
# the offline files and so not shipped (the shipped default.pt is demos-24k.pt's networks; README, "The one
# command with demonstrations"):
#   picking-cli train --config configs/final.yaml --out runs/final      # the same command resumes it
# 1. 12,000 env steps of the change-detection heuristic alone on the training mix (randomized and
#    close-to-wall drops of 1-6 training objects), both cores, no learner in the loop (picking/collect.py);
# 2. 3,000 updates on them alone: critics on their outcomes, the actors cloned toward the grasps that held
#    and the shifts that moved the objects (bc_weight, decaying over bc_updates), colours augmented;
# 3. 1,500 online env steps of hybrid SAC with two workers, half of every batch still from the
#    demonstrations (demo_share, RLPD style), epsilon-greedy with the heuristic 0.3 -> 0.1.
# 13,500 env steps in all, not the issue's 30,000: on 2026-12-23 a heuristic env step cost 0.7 core-s here
# (2.8 a second from two collectors, against 3.9 the day before on the same code) and an update 0.7 s, so
# 30,000 steps alone fill the 3 h; this split keeps the updates the networks need and ends in about 2 h
# (docs/learner.md). Networks of 32 x 128 channels (0.28x the paper's FLOPs per decision).
# The paper's learner: configs/paper.yaml. The shipped run (online only): configs/final-online.yaml.
scene: train_mix
algo: hybrid_sac
demo_steps: 12000
demo_workers: 2
pretrain_updates: 3000
demo_share: 0.5
steps: 1500
workers: 2
updates_per_step: 0.25
learner_threads: 2
max_minutes: 180
policy:
  encoder_width: 32
  head_channels: 128
  bc_weight: 1.0
  bc_updates: 8000
  bc_shifts: true
  unlikely_grasps_after: grasps
  heuristic_candidates: false
  epsilon_start: 0.3
  epsilon_end: 0.1
  epsilon_decay_steps: 1500
