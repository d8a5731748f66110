# Seconds, for tests: tiny images, BEV 32x32 at 2 m/px, a few dozen scenes, a few steps.
seed: 0
data:
  splits: {navtrain: 32, navval: 8, navtest: 8, navhard: 4, navsafe: 4}
  batch_size: 8
  eval_batch_size: 8
trainer:
  max_epochs: 2
  log_every_n_steps: 1
  progress_bar: false
optim:
  warmup_steps: 2
eval:
  num_pictures: 1
