# The paper's scale, for GPUs.
seed: 0
trainer:
  accelerator: auto
  precision: 16-mixed
