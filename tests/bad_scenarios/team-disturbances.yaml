# expect: disturbances
# disturbances are simulated for the paper's models only, not yet for teams
name: bad
model: team
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: circle, center: [0, 0], radius: 2.0, rate: 0.2, phase: 0}
followers:
  - {name: a, pose: [1.5, -0.5, pi/2], leader: leader, l: 0.5, psi: pi}
disturbances: {pose_noise: [0.01, 0.01]}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}
