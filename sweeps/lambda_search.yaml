# TPE search over the lambda weights of L_total (paper Sec. 3.4) for the full model.
# Objective: navval EPDMS after training; trials are pruned from the per-epoch val/EPDMS.
study: lambda-search
kind: tpe
description: >-
  TPE search (log-uniform) over the SUPER-AD loss weights of the full model, maximising navval EPDMS,
  median-pruned on the per-epoch validation EPDMS.
profile: cpu
seeds: [0]
splits: [navval]
search:
  variant: full
  n_trials: 16
  metric: navval/EPDMS
  direction: maximize
  prune_metric: val/EPDMS
  pruner: {startup_trials: 4, warmup_epochs: 1}
  sampler_seed: 0
  params:
    perc: {key: loss.perc, low: 0.1, high: 10.0}
    focal: {key: loss.focal, low: 0.1, high: 10.0}
    dice: {key: loss.dice, low: 0.1, high: 10.0}
    det: {key: loss.det, low: 0.1, high: 10.0}
    cls: {key: loss.cls, low: 0.1, high: 10.0}
    traj: {key: loss.traj, low: 0.1, high: 10.0}
    rank: {key: loss.rank, low: 0.05, high: 5.0}
    intent: {key: loss.intent, low: 0.05, high: 5.0}
    center: {key: loss.center, low: 0.01, high: 1.0}
table:
  title: "Lambda search: trials by navval EPDMS"
  columns: [EPDMS]
  percent: true
  chart: [EPDMS]
