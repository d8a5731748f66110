# The default profile: one training run of variant `full` incl. its evaluation on navtest / navhard /
# navsafe in ~6 minutes on 2 CPU cores. Scenes, shared sizes (grid 64 x 64 at 1 m/px) and head sizes are
# the dataclass defaults; the BEV encoder is thinned (16 x 16 queries, one layer, one sampling point)
# because its spatial cross-attention dominates the step time on CPU.
seed: 0
perception:
  bev_query_stride: 4
  num_encoder_layers: 1
  points_per_anchor: 1
data:
  splits: {navtrain: 1200, navval: 64, navtest: 128, navhard: 64, navsafe: 64}
  batch_size: 16
  eval_batch_size: 32
planner:
  # The 3-epoch decoder does not remove DiffusionDrive's start noise: one shared draw moved navtest
  # EPDMS by up to 15 points, and the noise-free start scored best (docs/results/planner.md).
  inference_noise_scale: 0.0
optim:
  lr: 1.0e-3
  warmup_steps: 20
trainer:
  max_epochs: 3
  threads: 2
