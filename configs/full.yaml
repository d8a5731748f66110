# The paper's scale, for GPUs: 6 surround cameras at 256x128, BEV 256x256 at 0.25 m/px,
# a ResNet-18 trunk at full width, 256-channel BEV, 20 anchors, 100 epochs of DDP at bf16-mixed.
seed: 0
sizes:
  grid: {x_min: -16.0, x_max: 48.0, y_min: -32.0, y_max: 32.0, resolution: 0.25}
  map_elements: 60
  map_points: 20
  embed_dim: 256
scenes:
  profile: full
  cameras:
    - {name: CAM_0, yaw_deg: 0.0, hfov_deg: 70.0}
    - {name: CAM_1, yaw_deg: 60.0, hfov_deg: 70.0}
    - {name: CAM_2, yaw_deg: 120.0, hfov_deg: 70.0}
    - {name: CAM_3, yaw_deg: -180.0, hfov_deg: 70.0}
    - {name: CAM_4, yaw_deg: -120.0, hfov_deg: 70.0}
    - {name: CAM_5, yaw_deg: -60.0, hfov_deg: 70.0}
  image_width: 256
  image_height: 128
  texture_resolution: 0.1
perception:
  width_multiplier: 1.0
  feature_levels: [1, 2, 3]
  num_heads: 8
  num_encoder_layers: 3
  bev_query_stride: 4
  points_per_anchor: 4
  mc_samples: 20
  num_decoder_layers: 3
planner:
  num_anchors: 20
  d_model: 256
  num_heads: 8
  ffn_dim: 1024
  num_layers: 2
  point_embed_dim: 64
data:
  splits: {navtrain: 100000, navval: 2000, navtest: 12000, navhard: 450, navsafe: 1000}
  batch_size: 64
  eval_batch_size: 64
  num_workers: 8
  build_workers: 16
  decoded_shards: 16   # 16 x 38 MB per loader process; 100000 scenes are 1563 shards (see README)
  pin_memory: true
optim:
  lr: 6.0e-4
  weight_decay: 1.0e-4
  warmup_steps: 2000
  min_lr: 1.0e-6
trainer:
  accelerator: auto
  devices: 8
  strategy: ddp
  precision: bf16-mixed   # CUDA only: a CPU run trains in 32-true (superad.modeling.precision)
  channels_last: true     # NHWC conv weights for cuDNN's tensor-core kernels; ignored on the CPU
  max_epochs: 100
  log_every_n_steps: 50
eval:
  workers: 16
  num_pictures: 8
