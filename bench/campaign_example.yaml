# The issue's example campaign over the paper's gear (rlg campaign bench/campaign_example.yaml).
# Angles in radians (REP 103): 0-20 degrees is 0-0.349 rad.
terrain.slope_rad: {uniform: [0.0, 0.349]}
# friction of the ground under the feet: normal, truncated to 0.2-1.2
ground.mu_static: {normal: [0.6, 0.1], clip: [0.2, 1.2]}
# a lateral gust (1 - cos, 0.5 s) arriving at 1.6 s, about when the feet touch down
wind.gust_force_n: {normal: [0.0, 3.0], clip: [-15.0, 15.0]}
# a moving ship deck three landings in ten
terrain.kind: {choice: [slope, deck], p: [0.7, 0.3]}
scenario.descent_rate_m_s: {uniform: [0.3, 0.9]}
