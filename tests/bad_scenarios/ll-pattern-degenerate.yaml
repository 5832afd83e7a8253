# expect: formation
# j straight behind the leader, centre at (-0.6, 0); k's hand point at (-0.3, 0) is the only
# point 0.3 m from both: collinear with the leader and j, so G is singular
name: bad
model: l-l
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:
  - {name: j, pose: [0.8, -0.4, pi/2]}
  - {name: k, pose: [0.8, -0.8, pi/2]}
formation: {l_ij: 0.5, psi_ij: pi, l_ik: 0.3, l_jk: 0.3}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5, 0.5, 0.5], S: [1, 1, 1, 1], K: [0.8, 0.8, 0.8, 0.8]}
