# Figure 9 of the paper (section 5). The paper states T, delta, the weights, the limits,
# the leader, the pattern and the initial poses; it never states the hand-point offset d, so
# d = 0.1 m here is our assumption.
name: paper-fig9
description: "Paper fig. 9: l-l control, sinusoid leader, j starts at (0.5, 1, 0) and k at (1, 0, pi/2); d = 0.1 m assumed (the paper never states d)"
model: l-l
duration: 60.0          # simulated seconds
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0; d = 0.1 m is our assumption
leader: {path: sinusoid, x0: pi/5, speed: 0.2, amplitude: 1, wavenumber: 1}
followers:              # two followers (j, then k); followers start at rest
  - {name: j, pose: [0.5, 1.0, 0]}
  - {name: k, pose: [1.0, 0, pi/2]}
formation: {l_ij: 0.5, psi_ij: 3*pi/4, l_ik: 0.5, l_jk: 0.5*sqrt(2)}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5, 0.5, 0.5], S: [1, 1, 1, 1], K: [0.8, 0.8, 0.8, 0.8], terminal_region: true}
