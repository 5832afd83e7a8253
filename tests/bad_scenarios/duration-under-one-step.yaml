# expect: duration
# a run shorter than one control step does nothing
name: paper-fig2
description: "Paper fig. 2: l-psi control, circle leader, follower j starts at (1, -0.8, pi/2); d = 0.1 m assumed (the paper never states d)"
model: l-psi
duration: 0.05          # shorter than one control step
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0; d = 0.1 m is our assumption
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:              # one follower (j); followers start at rest
  - {name: j, pose: [1.0, -0.8, pi/2]}
formation: {l_ij: 0.5, psi_ij: pi}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true}
