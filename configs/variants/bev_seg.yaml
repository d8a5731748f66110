# Table 4 row "Our BEV Enc (Seg)": deterministic segmentation; candidates weighted by S_safe of softmax(mu)
# (the `seg` scorer of bev_seg_unc; the two rows differ only in variant.seg_uncertainty).
variant:
  seg_uncertainty: false
  vector_map: false
  lane_regularization: false
planner:
  scoring:
    mode: seg
