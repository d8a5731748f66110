# Table 3 row "Our BEV Enc (Seg Unc)": logit mean + sigma, MC L_perc; candidates weighted by S_safe.
variant:
  seg_uncertainty: true
  vector_map: false
  lane_regularization: false
planner:
  scoring:
    mode: seg_unc
