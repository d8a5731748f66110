# Table 4 row "Our BEV Enc (Seg+Lane)": bev_seg plus the lane-following regularization (L_intent, L_center).
variant:
  seg_uncertainty: false
  vector_map: false
  lane_regularization: true
planner:
  scoring:
    mode: seg
