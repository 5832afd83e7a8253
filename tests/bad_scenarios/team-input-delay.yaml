# expect: mpc.input_delay
# the team controller does not predict through an input delay yet
name: bad
model: team
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: circle, center: [0, 0], radius: 2.0, rate: 0.2, phase: 0}
followers:
  - {name: a, pose: [1.5, -0.5, pi/2], leader: leader, l: 0.5, psi: pi}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], input_delay: 1}
