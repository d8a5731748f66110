# Paper Table 3 (uncertainty ablation): which map uncertainty helps the planner in safety-critical scenes.
# Every row is trained at every seed; the table shows our mean +/- std per split beside the paper's numbers.
study: ablation-unc
kind: grid
description: >-
  SUPER-AD Table 3 analogue: BEV encoder without a score map, with vector-map uncertainty, with
  segmentation uncertainty (S_safe), and the full model, scored with EPDMS on navhard and navsafe.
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
# Each checkpoint is scored with 3 independent draws of the planner's inference noise (their mean).
inference_draws: 3
# The paper's claims this table can check, each as a paired difference with a 95 % interval and a verdict.
claims:
  - bev_seg_unc > bev on navhard DAC  # a segmentation score map helps where the road is hard
  - bev_seg_unc > bev on EPDMS
  - bev_seg_unc > bev_vector_unc on EPDMS
  - full > bev_seg_unc on EPDMS
rows:
  - name: bev
    label: Our BEV Enc
    paper: {NC: 95.60, DAC: 73.43, DDC: 96.14, TLC: 99.64, EPDMS: 59.70}
  - name: bev_vector_unc
    label: Our BEV Enc (Vector Unc)
    paper: {NC: 96.41, DAC: 73.07, DDC: 97.94, TLC: 99.82, EPDMS: 59.02}
  - name: bev_seg_unc
    label: Our BEV Enc (Seg Unc)
    paper: {NC: 95.78, DAC: 84.56, DDC: 97.67, TLC: 99.64, EPDMS: 69.19}
  - name: full
    label: Ours
    paper: {NC: 97.44, DAC: 83.75, DDC: 97.44, TLC: 99.64, EPDMS: 69.74}
table:
  title: "Table 3 analogue: uncertainty ablation (EPDMS safety components)"
  columns: [NC, DAC, DDC, TLC, EPDMS]
  percent: true
  paper_source: >-
    SUPER-AD paper, Table 3: NAVSIM NAVHARD & NAVSAFE, camera-only, one number per row (not per split,
    no std); our numbers are on our procedural world, so compare trends, not values.
  chart: [EPDMS, DAC]
