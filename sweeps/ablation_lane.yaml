# Paper Table 4 (lane-following regularization): trajectory-robustness components of EPDMS.
study: ablation-lane
kind: grid
description: >-
  SUPER-AD Table 4 analogue: BEV encoder, + deterministic segmentation scoring, + lane-following
  regularization, and the full model, scored with EPDMS on navhard and navsafe.
profile: cpu
seeds: [0, 1]
splits: [navhard, navsafe]
# Sizes per profile, from the power estimate printed before the study starts (`superad sweep <file>
# --power-only --profile P` prints it alone). cpu: 64 navhard groups (512 tokens) and 512 navsafe tokens
# at 3 seeds resolve a ~9-point EPDMS difference (MDE 8.8 on navhard, 4.3 on navsafe, at 80 % power);
# the training budget stays the cpu profile's (1200 scenes, 3 epochs), so 12 cells fit 60 min on 2 cores.
# full (GPUs): 512 navhard groups and 4096 navsafe tokens at 5 seeds resolve 3.1 and 1.5 points.
profiles:
  cpu:
    seeds: [0, 1, 2]
    overrides: [data.splits.navhard=512, data.splits.navsafe=512]
  full:
    seeds: [0, 1, 2, 3, 4]
    overrides: [data.splits.navhard=4096, data.splits.navsafe=4096]
inference_draws: 3
claims:
  - bev_seg_lane > bev_seg on LK  # lane-following regularization keeps the ego in its lane
  - bev_seg_lane > bev_seg on EPDMS
  - full > bev_seg_lane on EPDMS
rows:
  - name: bev
    label: Our BEV Enc
    paper: {EP: 84.16, TTC: 93.54, LK: 94.08, HC: 97.49, EC: 75.21, EPDMS: 59.70}
  - name: bev_seg
    label: Our BEV Enc (Seg)
    paper: {EP: 85.02, TTC: 93.89, LK: 94.97, HC: 97.49, EC: 81.80, EPDMS: 66.55}
  - name: bev_seg_lane
    label: Our BEV Enc (Seg+Lane)
    paper: {EP: 84.78, TTC: 94.08, LK: 95.87, HC: 97.67, EC: 77.78, EPDMS: 67.78}
  - name: full
    label: Ours
    paper: {EP: 83.32, TTC: 94.88, LK: 96.05, HC: 97.31, EC: 82.59, EPDMS: 69.74}
table:
  title: "Table 4 analogue: lane-following regularization (EPDMS robustness components)"
  columns: [EP, TTC, LK, HC, EC, EPDMS]
  labels: {HC: C (HC)}
  percent: true
  paper_source: >-
    SUPER-AD paper, Table 4: NAVSIM NAVHARD & NAVSAFE, camera-only, one number per row (not per split,
    no std); the paper's C is EPDMS's history comfort HC. Our numbers are on our procedural world.
  chart: [EPDMS, DAC]
