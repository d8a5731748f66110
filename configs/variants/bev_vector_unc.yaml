# Table 3 row "Our BEV Enc (Vector Unc)": vector-map head with Laplace scales; candidates weighted by map uncertainty.
variant:
  seg_uncertainty: false
  vector_map: true
  lane_regularization: false
planner:
  scoring:
    mode: vector_unc
