# The paper's figure 2 written as a formation graph: one follower j with an l-psi link to the
# virtual leader is exactly the paper's l-psi problem (see paper-fig2.yaml). As there, the
# paper never states the hand-point offset d; d = 0.1 m is our assumption.
name: team-paper-fig2
description: "Paper fig. 2 as a team scenario: one l-psi link j -> leader (0.5, pi), circle leader, j starts at (1, -0.8, pi/2); d = 0.1 m assumed"
model: team
duration: 40.0          # simulated seconds
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}   # v_min is 0
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:              # each follower carries its link; followers start at rest
  - {name: j, pose: [1.0, -0.8, pi/2], leader: leader, l: 0.5, psi: pi}
# The paper's cost and first guess, as paper-fig2 has them (a team otherwise defaults to a
# penalty on input changes, rate_weight [0.1, 0.05], and start_factor 1).
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true, rate_weight: [0, 0], start_factor: 10}
