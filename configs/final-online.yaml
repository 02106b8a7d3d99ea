# The run of models/policies/online.pt, the policy shipped as default.pt from 2026-12-15 to 2026-12-24 (online hybrid SAC only; README, "Training"):
#   picking-cli train --config configs/final-online.yaml --out runs/final-hybrid
# The same as the flags --scene train --steps 20000 --workers 1 --updates-per-step 1.0 --learner-threads 2
# --max-minutes 180; every other field (TrainConfig, HybridSACConfig) keeps its default.
scene: train
algo: hybrid_sac
steps: 20000
workers: 1
updates_per_step: 1.0
learner_threads: 2
max_minutes: 180
