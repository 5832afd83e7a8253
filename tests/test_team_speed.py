"""A team step's shared bookkeeping and its worker processes change no number, only speed."""

import gc
import os
import signal

import numpy as np
import pytest

from formation_mpc.control import workers
from formation_mpc.control.parallel import split, stack_plans
from formation_mpc.control.team import PARALLEL_MIN_FOLLOWERS, TeamMPC, plan_track
from formation_mpc.control.tracks import SharedStep, nearest_rows, nearest_rows_of_many, plan_tracks
from formation_mpc.control.workers import WorkerError, WorkerPool
from formation_mpc.core.errors import ConfigurationError
from formation_mpc.core.robot import RobotSpec, arc_step
from formation_mpc.formations.graph import FormationGraph, Link
from formation_mpc.leaders import Circle
from formation_mpc.mpc import Avoidance, MPCSettings
from formation_mpc.scenarios import load_scenario
from formation_mpc.scenarios.building import build_team_controller
from formation_mpc.sim.team import simulate_team

ROBOT = RobotSpec()


@pytest.fixture(autouse=True)
def _bounded_waits(monkeypatch):
    """Every wait for a worker in these tests ends within a minute."""
    monkeypatch.setattr(workers, "START_TIMEOUT", 120.0)
    monkeypatch.setattr(workers, "CALL_TIMEOUT", 60.0)
    monkeypatch.setattr(workers, "STOP_TIMEOUT", 5.0)


def _graph():
    """Six robots: a wedge of l-psi links and one l-l link behind two of them."""
    links = [
        Link("a", ("leader",), "l-psi", (0.5, 3 * np.pi / 4)),
        Link("b", ("leader",), "l-psi", (0.5, -3 * np.pi / 4)),
        Link("c", ("a",), "l-psi", (0.5, 3 * np.pi / 4)),
        Link("d", ("b",), "l-psi", (0.5, -3 * np.pi / 4)),
        Link("e", ("c", "d"), "l-l", (0.9, 0.9)),
        Link("f", ("e",), "l-psi", (0.4, np.pi)),
    ]
    return FormationGraph(tuple(links))


def _team(workers_, **kw):
    kw.setdefault("avoidance", Avoidance(safety_radius=0.3, n_neighbors=3, n_obstacles=1))
    kw.setdefault("obstacles", np.array([[3.0, 2.5, 0.3]]))
    return TeamMPC(_graph(), ROBOT, MPCSettings(), workers=workers_, **kw)


def _initial():
    return np.array(
        [
            [3.6, -0.4, 1.5],
            [4.4, -0.4, 1.6],
            [3.3, -0.9, 1.5],
            [4.7, -0.8, 1.6],
            [4.0, -1.2, 1.57],
            [4.05, -1.6, 1.57],
        ]
    )


def _run(team, steps=8, drop=None):
    """Commands, costs and published plans of ``steps`` closed-loop steps."""
    leader = Circle(radius=4.0, rate=0.1)
    poses = _initial()
    out = []
    for k in range(steps):
        plans = team.published_plans()
        if drop is not None and k % 3 == 2:
            plans = {n: p for n, p in plans.items() if n != drop}
        u, info = team.step(0.2 * k, poses, leader, plans=plans)
        costs = [info.per_robot[n].cost for n in team.names]
        published = np.stack([team.published_plans()[n] for n in team.names])
        out.append((u.copy(), np.array(costs), published, list(info.per_robot)))
        poses = arc_step(poses, u, 0.2)
    return out


def _assert_same(a, b):
    for (ua, ca, pa, na), (ub, cb, pb, nb) in zip(a, b, strict=True):
        assert np.array_equal(ua, ub)
        assert np.array_equal(ca, cb, equal_nan=True)
        assert np.array_equal(pa, pb)
        assert na == nb


def test_tracks_of_all_robots_at_once_equal_each_robot_s_own():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-5, 5, (7, 3))
    plans = np.stack([rng.uniform(-1, 1, (10, 2)) for _ in range(7)])
    plans[2, :, 1] = 0.0  # straight lines
    plans[4, 3] = [0.5, 1e-12]  # the series branch of sin(a)/a
    p_all, u_all = plan_tracks(poses, plans, 0.2)
    for j in range(7):
        one = plan_track(poses[j], plans[j], 0.2, 1.0)
        assert np.array_equal(one.poses, p_all[:, j])
        assert np.array_equal(one.inputs, u_all[:, j])
        # the per-interval steps of arc_step, one robot at a time
        p = poses[j]
        for n in range(10):
            p = arc_step(p, plans[j, n], 0.2)
            assert np.array_equal(p, p_all[2 * n + 2, j])


def test_nearest_rows_are_a_stable_argsort_s_first():
    rng = np.random.default_rng(1)
    for _ in range(200):
        d = rng.integers(0, 6, rng.integers(1, 60)).astype(float)  # many ties
        if rng.random() < 0.2:
            d[rng.integers(0, len(d))] = np.nan
        k = int(rng.integers(1, 6))
        assert np.array_equal(nearest_rows(d, k), np.argsort(d, kind="stable")[:k])


def test_split_and_stacked_plans():
    assert split(["a", "b", "c", "d", "e"], 2) == [("a", "c", "e"), ("b", "d")]
    assert split(["a"], 4) == [("a",)]
    plans = {"a": np.ones((3, 2)), "c": 2 * np.ones((3, 2))}
    stacked, arrived = stack_plans(plans, ["a", "b", "c"])
    assert stacked.shape == (3, 3, 2) and arrived == [True, False, True]
    assert np.array_equal(stacked[1], np.zeros((3, 2)))
    assert stack_plans({"a": np.ones((3, 2))}, ["a"])[1] is None


def test_results_do_not_depend_on_how_the_followers_are_split():
    ref = _run(_team(1))
    for k in (2, 3):
        with _team(k) as team:
            assert team.workers == k
            team.start()
            assert len(team.worker_pids) == k - 1  # this process steps a share too
            _assert_same(ref, _run(team))


def test_lost_plans_give_the_same_results_in_workers():
    # A robot's plan missing from those received: held at its pose by the filter, and its
    # follower's step is refused the same way in both (it needs the plan of its ref).
    ref = _run(_team(1), drop="f")
    with _team(2) as team:
        _assert_same(ref, _run(team, drop="f"))
    one, two = _team(1), _team(2)
    try:
        for team in (one, two):
            plans = {n: p for n, p in team.published_plans().items() if n != "a"}
            with pytest.raises(ConfigurationError, match="no plan of 'a', which 'c' follows"):
                team.step(0.0, _initial(), Circle(radius=4.0, rate=0.1), plans=plans)
    finally:
        two.close()


def test_reset_and_close_start_again_from_zero_input():
    ref = _run(_team(1), steps=3)
    team = _team(2)
    try:
        _run(team, steps=2)
        team.reset()
        _assert_same(ref, _run(team, steps=3))
        team.close()
        assert team.worker_pids == []
        _assert_same(ref, _run(team, steps=3))  # new workers, from zero input
    finally:
        team.close()


def test_workers_by_team_size():
    assert _team(None).workers == 1
    n = PARALLEL_MIN_FOLLOWERS
    links = tuple(Link(f"f{i}", ("leader",), "l-psi", (0.5 * (i + 1), np.pi)) for i in range(n))
    big = TeamMPC(FormationGraph(links), ROBOT, MPCSettings(), compile=False)
    assert big.workers == min(2, len(os.sched_getaffinity(0)))
    with pytest.raises(ConfigurationError, match="workers"):
        _team(0)
    with pytest.raises(ConfigurationError, match="followers: not in the graph: z"):
        _team(1, followers=["a", "z"])
    part = _team(1, followers=["e", "a"])
    assert part.followers == ("a", "e") and set(part.controllers) == {"a", "e"}


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone for our purposes; the pool reaps its own
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split()[2] != "Z"


class _Echo:
    """A worker's object for the pool tests."""

    def __init__(self, part):
        self.part = part

    def who(self, x):
        return self.part, x, os.getpid()

    def fail(self):
        raise ValueError("asked to fail")


def _echo(part):
    return _Echo(part)


def _broken(part):
    raise RuntimeError("cannot build")


def test_pool_calls_every_worker_and_stops_them_on_every_path():
    with WorkerPool(_echo, [("a",), ("b", "c")]) as pool:
        got = pool.call("who", [(1,), (2,)])
        assert [g[:2] for g in got] == [(("a",), 1), (("b", "c"), 2)]
        pids = [g[2] for g in got]
        assert all(_alive(p) for p in pids)
        with pytest.raises(ValueError, match="asked to fail"):
            pool.call("fail", [(), ()])
        assert pool.call("who", [(3,), (4,)])[1][1] == 4  # still usable after an error
        os.kill(pids[0], signal.SIGINT)  # a terminal's interrupt is the parent's to handle
        assert pool.call("who", [(5,), (6,)])[0][1] == 5
    assert not any(_alive(p) for p in pids)  # the with block closed it

    pool = WorkerPool(_echo, [("a",)])
    (pid,) = [g[2] for g in pool.call("who", [(0,)])]
    del pool
    gc.collect()
    assert not _alive(pid)  # garbage-collected: stopped

    pool = WorkerPool(_echo, [("a",), ("b",)])
    pids = [g[2] for g in pool.call("who", [(0,), (0,)])]
    os.kill(pids[0], signal.SIGKILL)
    with pytest.raises(WorkerError, match="died"):
        pool.call("who", [(0,), (0,)])
    assert not any(_alive(p) for p in pids)  # a dead worker closes the pool
    with pytest.raises(WorkerError, match="closed"):
        pool.call("who", [(0,), (0,)])

    with pytest.raises(RuntimeError, match="cannot build"):
        WorkerPool(_broken, [("a",)])


def test_a_team_s_workers_stop_when_it_is_collected():
    team = _team(2)
    _run(team, steps=1)
    assert len(team.worker_pids) == 1
    pids = team.worker_pids
    del team
    gc.collect()
    assert not any(_alive(p) for p in pids)


def test_the_filter_s_test_for_all_robots_at_once_is_its_own():
    from formation_mpc.control.safety import SafetyFilter

    rng = np.random.default_rng(7)
    obstacles = np.array([[0.0, 0.0, 0.3], [1.0, 0.5, 0.2]])
    sf = SafetyFilter(ROBOT, 0.3, 0.2, obstacles)
    seen = set()
    for _ in range(60):
        n = 8
        poses = np.column_stack([rng.uniform(-1, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        commands = np.column_stack([rng.uniform(-0.2, 1.2, n), rng.uniform(-2, 2, n)])
        first = np.column_stack([rng.uniform(0, 0.8, n), rng.uniform(-1, 1, n)])
        arcs = sf.predict(poses, first)
        d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        near = [[j for j in np.nonzero(d[i] <= sf.reach())[0].tolist() if j != i] for i in range(n)]
        ok = sf.passes(poses, commands, arcs, near)
        for i in range(n):
            others = arcs[:, near[i]] if near[i] else None
            sent, outcome = sf.filter(poses[i], commands[i], others, [str(j) for j in near[i]])
            assert ok[i] == (outcome is None)
            if ok[i]:
                assert np.array_equal(sent, ROBOT.saturate(commands[i]))
            seen.add(bool(ok[i]))
    assert seen == {True, False}
    poses[0, 0] = np.nan
    assert not sf.passes(poses, commands, arcs, near)[0]


def test_followers_of_a_kind_share_one_fused_step_and_keep_their_own_solver():
    from formation_mpc.control.solvers import SharedStepSQP

    team = _team(1)
    solvers = {n: c.solver for n, c in team.controllers.items()}
    assert all(isinstance(s, SharedStepSQP) for s in solvers.values())
    assert len({id(s) for s in solvers.values()}) == len(solvers)
    k = MPCSettings().max_iterations
    lpsi = {id(solvers[n].step_function(k)) for n in "abcdf"}
    assert len(lpsi) == 1 and id(solvers["e"].step_function(k)) not in lpsi


def test_distances_of_many_rows_at_once_are_each_row_s_own():
    from formation_mpc.control.tracks import SharedStep

    rng = np.random.default_rng(5)
    poses = rng.uniform(-30, 30, (40, 3))
    shared = SharedStep(0.0, poses, {}, [f"r{i}" for i in range(40)], 0.2)
    shared.measure([3, 7, 39])
    for row in (3, 7, 39, 12):
        assert np.array_equal(shared.distances(row), np.hypot(*(poses[:, :2] - poses[row, :2]).T))


def test_a_team_whose_worker_died_starts_new_ones_after_reset():
    ref = _run(_team(1), steps=2)
    team = _team(2)
    try:
        _run(team, steps=1)
        pids = team.worker_pids
        os.kill(pids[0], signal.SIGKILL)
        os.waitpid(pids[0], 0)  # gone, its pipe closed, before the next step sends to it
        with pytest.raises(WorkerError, match="died"):
            _run(team, steps=1)
        assert not any(_alive(p) for p in pids)
        team.reset()
        _assert_same(ref, _run(team, steps=2))
        assert set(team.worker_pids).isdisjoint(pids)
    finally:
        team.close()


def _same_info(a, b):
    import dataclasses

    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), f.name
        else:
            assert type(x) is type(y) and repr(x) == repr(y), f.name


def test_packed_diagnostics_unpack_to_the_same_values():
    import pickle

    from formation_mpc.control.parallel import pack_infos, unpack_infos
    from formation_mpc.control.safety import SafetyOutcome

    team = _team(1)
    leader = Circle(radius=4.0, rate=0.1)
    poses = _initial()
    seen_safety = seen_cert = False
    for k in range(6):
        u, info = team.step(0.2 * k, poses, leader)
        infos = list(info.per_robot.values())
        if k == 2:  # one follower's arrays of another shape, and a certificate missing
            infos[1].plan = infos[1].plan[:3]
            infos[2].certificate = None
        if k == 3:  # an outcome of the filter among the extras
            x, y, th = poses[0]
            ahead = team.safety.predict(
                [[x + 0.35 * np.cos(th), y + 0.35 * np.sin(th), th]], [0, 0]
            )
            infos[0].extra["safety"] = team.safety.filter(poses[0], [0.8, 0.0], ahead, ["b"])[1]
        back = unpack_infos(pickle.loads(pickle.dumps(pack_infos(infos))))
        assert len(back) == len(infos)
        for a, b in zip(infos, back, strict=True):
            _same_info(a, b)
        seen_safety |= any(isinstance(i.extra.get("safety"), SafetyOutcome) for i in back)
        seen_cert |= any(i.certificate is not None for i in back)
        poses = arc_step(poses, u, 0.2)
    assert seen_cert and seen_safety
    assert unpack_infos(pack_infos([])) == []


def test_pool_submits_and_collects_apart():
    with WorkerPool(_echo, [("a",), ("b",)]) as pool:
        pool.submit("who", [(1,), (2,)])
        assert [g[1] for g in pool.collect()] == [1, 2]
        with pytest.raises(WorkerError, match="no call to collect"):
            pool.collect()
        pool.submit("who", [(3,), (4,)])
        with pytest.raises(WorkerError, match="before the last one was collected"):
            pool.submit("who", [(5,), (6,)])
        assert pool.closed  # the answers due would have been taken for the next call's


@pytest.mark.parametrize("order", ["priority", "mutual"])
def test_whom_all_followers_keep_clear_of_at_once_is_each_one_s_own(order):
    team = _team(1, avoidance_order=order, compile=False)
    rng = np.random.default_rng(11)
    rows = list(range(len(team.names)))
    for trial in range(40):
        poses = rng.integers(0, 3, (6, 3)).astype(float)  # many ties
        if trial % 4 == 0:
            poses[rng.integers(0, 6), 0] = np.nan
        shared = SharedStep(0.0, poses, {}, team.names, team.dt)
        shared.measure(rows)
        dist = np.stack([shared.distances(r) for r in rows])
        many = team._keeps_clear_of_many(rows, dist)
        assert many == [team.keeps_clear_of(n, poses) for n in team.names]
    assert _team(1, avoidance=None)._keeps_clear_of_many(rows, dist) == [[]] * 6


def test_nearest_rows_of_many_are_each_row_s_own():
    rng = np.random.default_rng(2)
    for trial in range(300):
        m, c = rng.integers(1, 20), rng.integers(1, 30)
        d = rng.integers(0, 6, (m, c)).astype(float) if trial % 2 else rng.uniform(0, 9, (m, c))
        if trial % 5 == 0:
            d[rng.integers(0, m), rng.integers(0, c)] = np.nan
        if trial % 7 == 0:
            d[rng.integers(0, m), rng.integers(0, c)] = np.inf
        valid = rng.random((m, c)) < 0.7
        k = int(rng.integers(1, 6))
        for i, got in enumerate(nearest_rows_of_many(d, valid, k)):
            cand = np.nonzero(valid[i])[0]
            assert np.array_equal(got, cand[nearest_rows(d[i, cand], k)])


def test_distance_rows_are_the_rows_distances():
    from formation_mpc.control.tracks import SharedStep

    rng = np.random.default_rng(8)
    poses = rng.uniform(-10, 10, (12, 3))
    shared = SharedStep(0.0, poses, {}, [f"r{i}" for i in range(12)], 0.2)
    shared.measure([4, 1, 9])
    for rows in ([4, 1, 9], [1, 4], [2, 9, 2], []):
        block = shared.distance_rows(rows)
        assert block.shape == (len(rows), 12)
        for row, d in zip(rows, block, strict=True):
            assert np.array_equal(d, np.hypot(*(poses[:, :2] - poses[row, :2]).T))


def test_more_processes_than_followers_is_as_many_as_there_are_followers():
    """A team of one set to two processes steps in this one (it has nothing to split)."""
    sc = load_scenario("team-paper-fig2")
    ctrl = build_team_controller(sc)
    ctrl.workers = 2
    assert ctrl.workers == len(ctrl.followers) == 1
    with ctrl:
        res = simulate_team(
            graph=sc.team_graph(),
            robot=sc.robot_spec(),
            leader=sc.build_leader(),
            initial_poses=sc.initial_poses,
            duration=2 * sc.mpc.step,
            step=sc.mpc.step,
            controller=ctrl,
            safety_radius=sc.safety_radius,
        )
        assert ctrl.worker_pids == []  # no worker was started
    assert res.status == "completed"
    with pytest.raises(ConfigurationError, match="workers"):
        ctrl.workers = 0
