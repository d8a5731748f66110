# Table 3/4 row "Our BEV Enc": camera BEV encoder (seg + det heads) + diffusion planner, no score map.
variant:
  seg_uncertainty: false
  vector_map: false
  lane_regularization: false
planner:
  scoring:
    mode: none
