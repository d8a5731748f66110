# The default profile: one training run of variant `full` incl. its evaluation on navtest / navhard /
# navsafe in ~6 minutes on 2 CPU cores. Dataclass defaults are this profile's scale; values that matter
# for the time budget are restated here.
seed: 0
data:
  splits: {navtrain: 1200, navval: 64, navtest: 128, navhard: 64, navsafe: 64}
  batch_size: 16
  eval_batch_size: 32
trainer:
  max_epochs: 6
