# Figure 7 of the paper (section 5). The paper states T, delta, the weights, the limits,
# the leader, the pattern and the initial poses; it never states the hand-point offset d, so
# d = 0.1 m here is our assumption.
name: paper-fig7
description: "Paper fig. 7: l-l control, circle leader, j starts at (0.8, -0.4, pi/2) and k at (0.8, -0.8, pi/2); d = 0.1 m assumed (the paper never states d)"
model: l-l
duration: 40.0          # simulated seconds
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0; d = 0.1 m is our assumption
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:              # two followers (j, then k); followers start at rest
  - {name: j, pose: [0.8, -0.4, pi/2]}
  - {name: k, pose: [0.8, -0.8, pi/2]}
formation: {l_ij: 0.5, psi_ij: 3*pi/4, l_ik: 0.5, l_jk: 0.5*sqrt(2)}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5, 0.5, 0.5], S: [1, 1, 1, 1], K: [0.8, 0.8, 0.8, 0.8], terminal_region: true}
