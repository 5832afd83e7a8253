# expect: leader
# the recorded leader (leader-stands-still.csv) stops for 10 s: v_i = 0
name: bad
model: l-psi
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: csv, file: leader-stands-still.csv}
followers:
  - {name: j, pose: [-1.0, 0.5, 0]}
formation: {l_ij: 0.5, psi_ij: pi}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}
