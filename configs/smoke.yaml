# Seconds, for tests: 64x32 images, BEV 32x32 at 2 m/px, a few dozen scenes, a few steps.
# One train + eval of one variant must take < ~45 s on 2 cores.
seed: 0
sizes:
  grid: {x_min: -16.0, x_max: 48.0, y_min: -32.0, y_max: 32.0, resolution: 2.0}
  map_elements: 24
  map_points: 10
  embed_dim: 32
scenes:
  profile: smoke
  image_width: 64
  image_height: 32
  texture_resolution: 0.3
perception:
  width_multiplier: 0.125
  num_heads: 2
  num_encoder_layers: 1
  bev_query_stride: 2
  pillar_heights: [0.0, 0.9, 1.8]
  points_per_anchor: 1
  mc_samples: 4
  decoder_memory_size: 4
planner:
  num_anchors: 8
  d_model: 32
  num_heads: 2
  ffn_dim: 64
  num_layers: 1
  point_embed_dim: 32
data:
  splits: {navtrain: 32, navval: 8, navtest: 8, navhard: 4, navsafe: 4}
  batch_size: 8
  eval_batch_size: 8
optim:
  warmup_steps: 2
trainer:
  max_epochs: 2
  log_every_n_steps: 1
  progress_bar: false
eval:
  num_pictures: 1
