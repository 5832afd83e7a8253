# Figure 5 of the paper (section 5). The paper states T, delta, the weights, the limits,
# the leader, the pattern and the initial poses; it never states the hand-point offset d, so
# d = 0.1 m here is our assumption.
name: paper-fig5
description: "Paper fig. 5: l-psi control, sinusoid leader, pattern [0.5, 3pi/4], follower j starts at (1, 2, 0); d = 0.1 m assumed (the paper never states d)"
model: l-psi
duration: 60.0          # simulated seconds
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0; d = 0.1 m is our assumption
leader: {path: sinusoid, x0: pi/5, speed: 0.2, amplitude: 1, wavenumber: 1}
followers:              # one follower (j); followers start at rest
  - {name: j, pose: [1.0, 2.0, 0]}
formation: {l_ij: 0.5, psi_ij: 3*pi/4}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true}
