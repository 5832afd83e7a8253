# expect: formation.l_jk
# l_jk = 1.5 m > l_ij + l_ik + d = 1.1 m: no placement of the robots has this pattern
name: bad
model: l-l
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: circle, center: [0, 0], radius: 0.8, rate: 0.5, phase: 0}
followers:
  - {name: j, pose: [0.8, -0.4, pi/2]}
  - {name: k, pose: [0.8, -0.8, pi/2]}
formation: {l_ij: 0.5, psi_ij: 3*pi/4, l_ik: 0.5, l_jk: 1.5}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5, 0.5, 0.5], S: [1, 1, 1, 1], K: [0.8, 0.8, 0.8, 0.8]}
