# MAPPO-Lagrangian (eq. 15): a cost critic, the cost advantage in the policy loss
# (A_r - lambda * A_c) / (1 + lambda), lambda updated once per iteration against epsilon.
name: mappo_lag
