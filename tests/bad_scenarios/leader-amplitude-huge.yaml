# expect: leader.amplitude
# refused at the door (it and the wavenumber each): amplitude * wavenumber * speed
# overflowed, and the leader's speed was not a finite number
name: bad
model: l-psi
duration: 40.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: sinusoid, x0: 0, speed: 0.2, amplitude: 1e300, wavenumber: 1e300}
followers:
  - {name: j, pose: [1.0, -0.8, pi/2]}
formation: {l_ij: 0.5, psi_ij: pi}
mpc: {horizon: 2.0, step: 0.2, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8]}
