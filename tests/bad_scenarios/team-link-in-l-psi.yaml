# expect: followers[0].leader
# a follower's own link belongs to model team; model l-psi keeps its pattern in formation
name: bad
model: l-psi
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:
  - {name: j, pose: [1.0, -0.8, pi/2], leader: leader, l: 0.5, psi: pi}
formation: {l_ij: 0.5, psi_ij: pi}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true}
