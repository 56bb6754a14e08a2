"""Learning (DESIGN "Learning (rl/)"): vector env, online observations, buffer, cost (eq. 12),
the MAPPO(-Lagrangian) loop. It imports the simulator (events, reward eq. 13–14 live in
`coopuq.sim`); the simulator never imports it."""
