# Table 3 row "Our BEV Enc (Seg Unc)": logit mean + sigma, MC L_perc; candidates weighted by S_safe of the MC p-bar
# (the `seg` scorer of bev_seg; the two rows differ only in variant.seg_uncertainty).
variant:
  seg_uncertainty: true
  vector_map: false
  lane_regularization: false
planner:
  scoring:
    mode: seg
