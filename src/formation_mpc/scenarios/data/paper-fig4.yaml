# Figure 4 of the paper (section 5). The paper states T, delta, the weights, the limits,
# the leader, the pattern and the initial poses; it never states the hand-point offset d, so
# d = 0.1 m here is our assumption.
name: paper-fig4
description: "Paper fig. 4: as fig. 2, but follower j starts farther out and facing backwards at (1.5, -0.8, pi); d = 0.1 m assumed (the paper never states d)"
model: l-psi
duration: 40.0          # simulated seconds
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0; d = 0.1 m is our assumption
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:              # one follower (j); followers start at rest
  - {name: j, pose: [1.5, -0.8, pi]}
formation: {l_ij: 0.5, psi_ij: pi}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true}
