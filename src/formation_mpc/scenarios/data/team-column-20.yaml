# Twenty robots in single file (spacing 0.5 m) behind a leader on a figure eight (4 m
# half-width): the column crosses its own path at the centre, where its robots pass at
# least 0.9 m apart, so that collision avoidance (safety radius 0.3 m) never has to act.
#
# The hand-point offset d equals the spacing l. Down a chain of l-psi links a follower's
# heading answers its ref's with the gain |H(jw)|^2 = (v^2 + l^2 w^2) / (v^2 + d^2 w^2),
# above 1 at every nonzero frequency when d < l (|H| up to l/d): with d = 0.1 the wobble
# that the lemniscate's changing curvature excites grows about 3.5 times per link and
# saturates the turn rate from the 8th robot on. With d = l the gain is 1 and the column settles. The
# robots' centres are then l + d = 1 m apart on a straight stretch.
name: team-column-20
description: "20-robot column (spacing 0.5 m) behind a leader on a 4 m lemniscate at 0.05 rad/s; one MPC per robot, safety radius 0.3 m"
model: team
duration: 60.0
robot: {d: 0.5, v_max: 0.8, w_max: pi/2}
leader: {path: lemniscate, center: [0, 0], size: 4.0, rate: 0.05, phase: 0}
pattern: {type: column, n: 20, spacing: 0.5, start_offset: [-0.5, 0]}
safety_radius: 0.3
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true}
