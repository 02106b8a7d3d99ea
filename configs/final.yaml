# Demonstrations, pretraining and online hybrid SAC (ours; issue "the networks decide"), one command from
# scratch in at most 3 h here, at least 30,000 env steps (demonstrations and online together):
#   picking-cli train --config configs/final.yaml --out runs/final      # the same command resumes it
# 1. 28,000 env steps of the change-detection heuristic alone on the training mix (randomized and
#    close-to-wall drops of 1-6 training objects), both cores, no learner in the loop (picking/collect.py);
# 2. 5,000 updates on them alone: critics on their outcomes, the actors cloned toward the grasps that held
#    and the shifts that moved the objects (bc_weight, decaying over bc_updates), colours augmented;
# 3. 2,500 online env steps of hybrid SAC with two workers, half of every batch still from the
#    demonstrations (demo_share, RLPD style), epsilon-greedy with the heuristic 0.3 -> 0.1.
# 30,500 env steps in all; its run of 2026-12-24 (30,544 steps in 87 minutes) is demos-online-30k.pt, whose
# networks are the shipped default.pt (docs/learner.md, "The one command at 30,000 env steps"). The run
# of 2026-12-23 (12,000 + 3,000 updates + 1,500 online, on a host about 3x slower) is demos-online.pt.
# Networks of 32 x 128 channels (0.28x the paper's FLOPs per decision).
# The paper's learner: configs/paper.yaml. The online-only run (online.pt): configs/final-online.yaml.
scene: train_mix
algo: hybrid_sac
demo_steps: 28000
demo_workers: 2
pretrain_updates: 5000
demo_share: 0.5
steps: 2500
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
  epsilon_decay_steps: 2500
