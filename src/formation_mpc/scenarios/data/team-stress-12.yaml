# Twelve robots in four diamonds (pattern diamond: per diamond a left and a right robot on
# l-psi links to the robot ahead, and a back robot on an l-l link to those two) behind a
# leader on a sinusoid (its curvature changes all the time), through a field of nine
# obstacles between x = 1 and x = 9. Three pairs of obstacles narrow the way to 1.2 m
# between their edges, about a diamond's width (0.85 m between its left and right centres,
# plus 0.15 m each side, half the safety radius), and two sit on the leader's path, so the
# diamonds must squeeze, split round them and close up again.
#
# The safety filter keeps every pair at least safety_radius apart and every centre at least
# half of it from every obstacle's edge (measured: 0.333 m and 0.177 m; without the filter
# the soft terms alone let two robots come to 0.25 m). The input-rate penalty keeps the
# commands from chattering where links and obstacles compete. Here, in the squeeze at 32 s,
# the worst robot's measure depends on the weights more than anywhere else (with the teams'
# first-guess default, start_factor 1): (0.1, 0.1), set here, 0 steps a minute; the teams'
# default (0.1, 0.05) 5.3; (0.2, 0.1) 4. The leader passes the last obstacles at 52 s; every
# link has settled by 67 s.
#
# It turns the escape starts of teams with obstacles off (escape: false): with them, robots
# stopped facing obstacles in the squeezes after 50 s turn away, and an l-l back robot is
# pushed onto the wrong side of its two refs (the mirror image of its slot, which the two
# distances cannot tell apart). Its link brings it back across their line (it holds the side
# it started on), and the team settles by 66.8 s, but the crossing makes it chatter 3.3
# steps a minute.
name: team-stress-12
description: "12-robot diamond chain (l-psi and l-l links) behind a sinusoid leader through nine obstacles; safety radius 0.3 m"
model: team
duration: 90.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: sinusoid, x0: -4.0, speed: 0.25, amplitude: 1.0, wavenumber: 0.3}
pattern: {type: diamond, n: 12, spacing: 0.6, start_offset: [-0.5, 0]}
safety_radius: 0.3
obstacles:
  - {center: [1.0, 1.25], radius: 0.35}    # a pair across the path at x = 1
  - {center: [1.0, -0.65], radius: 0.35}
  - {center: [3.0, 0.78], radius: 0.22}    # on the path
  - {center: [5.0, 1.90], radius: 0.3}     # a pair at x = 5
  - {center: [5.0, 0.10], radius: 0.3}
  - {center: [6.0, -0.43], radius: 0.4}    # off to the right
  - {center: [7.0, 0.86], radius: 0.2}     # on the path
  - {center: [9.0, 1.38], radius: 0.35}    # a pair at x = 9
  - {center: [9.0, -0.52], radius: 0.35}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true, rate_weight: [0.1, 0.1], escape: false}
