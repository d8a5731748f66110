# The default profile: one run of variant `full` incl. evaluation in ~6 minutes on 2 CPU cores.
seed: 0
