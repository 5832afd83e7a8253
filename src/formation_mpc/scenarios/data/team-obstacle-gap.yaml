# A five-robot wedge (spacing 0.5 m, about 1.8 m wide) behind a leader driving straight
# through a gap between two round obstacles. The gap is 1.4 m wide between the obstacles'
# edges, and with the avoidance margin (half the safety radius) only 1.1 m is free for the
# robots' centres: the wedge has to squeeze through and open up again behind the gap.
name: team-obstacle-gap
description: "5-robot wedge (about 1.8 m wide) behind a straight leader through a 1.4 m gap between two obstacles; safety radius 0.3 m"
model: team
duration: 60.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: line, start: [-6, 0], heading: 0, speed: 0.3}
pattern: {type: wedge, n: 5, spacing: 0.5, start_offset: [-0.5, 0]}
safety_radius: 0.3
obstacles:
  - {center: [0, 1.3], radius: 0.6}
  - {center: [0, -1.3], radius: 0.6}
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true}
