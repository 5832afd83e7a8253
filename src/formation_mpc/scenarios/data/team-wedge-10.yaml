# Ten robots in a wedge (a V behind the leader, spacing 0.5 m) on a 4 m circle. Each
# follower runs its own MPC with local information (its refs' published plans); collision
# avoidance keeps centres 0.3 m apart. The robots start in their slots, 0.5 m behind.
# It gives the penalty on turn-rate changes as well as on speed changes that is now the
# teams' default, [0.1, 0.05], explicitly: under 1 cm / 0.01 rad of
# measurement noise with 20% of the plans lost, [0.1, 0] let commands chatter (121 steps a
# minute) and the links drift to 0.17 m / 0.84 rad; with [0.1, 0.05] no chatter and
# 0.057 m / 0.083 rad (README, robustness; docs/settings.md, rate_weight).
name: team-wedge-10
description: "10-robot wedge (spacing 0.5 m) behind a leader on a 4 m circle at 0.1 rad/s; one MPC per robot, safety radius 0.3 m"
model: team
duration: 60.0
robot: {d: 0.1, v_max: 0.8, w_max: pi/2}
leader: {path: circle, center: [0, 0], radius: 4.0, rate: 0.1, phase: 0}
pattern: {type: wedge, n: 10, spacing: 0.5, start_offset: [-0.5, 0]}
safety_radius: 0.3
mpc: {horizon: 2.0, step: 0.2, max_iterations: 5, P: [0.5, 0.5], S: [1, 1], K: [0.8, 0.8], terminal_region: true, rate_weight: [0.1, 0.05]}
