# Table 4 row "Our BEV Enc (Seg)": deterministic segmentation; candidates weighted by drivable probability.
variant:
  seg_uncertainty: false
  vector_map: false
  lane_regularization: false
planner:
  scoring:
    mode: seg
