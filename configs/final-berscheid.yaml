# The baseline's run for the side-by-side tables, with the same budget and the same fixes that are not
# specific to our method (only feasible actions run and are stored: heuristic_fallback on, store_rejected off,
# both TrainConfig defaults):
#   picking-cli train --config configs/final-berscheid.yaml --out runs/final-berscheid
scene: train
algo: berscheid
steps: 20000
workers: 1
updates_per_step: 1.0
learner_threads: 2
max_minutes: 180
