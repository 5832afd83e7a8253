"""Figures: the three panels, the solver statistics, atomic PNG writing, lazy imports."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")
PIL_Image = pytest.importorskip("PIL.Image")

from formation_mpc.core.errors import ConfigurationError  # noqa: E402
from formation_mpc.plots import figure as viz  # noqa: E402
from formation_mpc.results import SimResult  # noqa: E402

LIMITS = {"v_min": 0.0, "v_max": 0.8, "w_max": math.pi / 2, "d": 0.1}


# ---------------------------------------------------------------------------- synthetic runs
def _wrap_near(angle, centre):
    return centre + (angle - centre + np.pi) % (2 * np.pi) - np.pi


def _hand(pose, d):
    return pose[..., :2] + d * np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], axis=-1)


def _synthetic(model, desired, starts, *, duration=20.0, step=0.2, controller="mpc"):
    """A leader on the paper's circle and followers converging to their slots."""
    d = LIMITS["d"]
    t = np.arange(0.0, duration + step / 2, step)
    th_i = 0.5 * t + np.pi / 2
    leader = np.stack([0.8 * np.cos(0.5 * t), 0.8 * np.sin(0.5 * t), th_i], axis=1)
    leader_inputs = np.tile([0.4, 0.5], (len(t), 1))
    # slots as (l, psi) from the leader: j from the desired pattern, k at the mirror bearing
    slots = [(desired[0], desired[1])]
    if model == "l-l":
        slots.append((desired[2], 2 * np.pi - desired[1]))
    decay = np.exp(-t / 2.5)[:, None]
    poses = []
    for (dist, psi), start in zip(slots, starts, strict=True):
        hand = leader[:, :2] + dist * np.stack([np.cos(th_i + psi), np.sin(th_i + psi)], axis=1)
        centre = hand - d * np.stack([np.cos(th_i), np.sin(th_i)], axis=1)
        target = np.column_stack([centre, th_i])
        start = np.asarray(start, dtype=float)
        start[2] = _wrap_near(start[2], th_i[0])
        poses.append(target + (start - target[0]) * decay)
    follower_poses = np.stack(poses, axis=1)

    commands = np.empty((len(t) - 1, len(slots), 2))
    for f in range(len(slots)):
        dp = np.diff(follower_poses[:, f, :], axis=0) / step
        head = follower_poses[:-1, f, 2]
        commands[:, f, 0] = dp[:, 0] * np.cos(head) + dp[:, 1] * np.sin(head)
        commands[:, f, 1] = dp[:, 2]
    commands[:, :, 0] = np.clip(commands[:, :, 0], LIMITS["v_min"], LIMITS["v_max"])
    commands[:, :, 1] = np.clip(commands[:, :, 1], -LIMITS["w_max"], LIMITS["w_max"])

    hj = _hand(follower_poses[:, 0, :], d)
    rel = hj - leader[:, :2]
    states = [np.hypot(*rel.T), _wrap_near(np.arctan2(rel[:, 1], rel[:, 0]) - th_i, desired[1])]
    names, angles = ["l_ij", "psi_ij"], [False, True]
    if model == "l-l":
        hk = _hand(follower_poses[:, 1, :], d)
        states += [np.hypot(*(hk - leader[:, :2]).T), np.hypot(*(hk - follower_poses[:, 0, :2]).T)]
        names += ["l_ik", "l_jk"]
        angles += [False, False]
    k = len(t) - 1
    rng = np.random.default_rng(0)
    return SimResult(
        name=f"synthetic-{model}",
        model=model,
        step=step,
        times=t,
        leader_poses=leader,
        leader_inputs=leader_inputs,
        follower_names=["j", "k"][: len(slots)],
        follower_poses=follower_poses,
        commands=commands,
        state_names=names,
        angle_states=angles,
        states=np.column_stack(states),
        desired=np.asarray(desired, dtype=float),
        limits=dict(LIMITS),
        diagnostics={
            "cost": list(np.linspace(1.0, 0.0, k)),
            "iterations": list(rng.integers(1, 6, k)),
            "status": ["Solve_Succeeded"] * k,
            "solve_ms": list(rng.uniform(2.0, 15.0, k)),
            "terminal_ok": [True] * k,
        },
        controller=controller,
    )


def lpsi_result(**kwargs):
    return _synthetic("l-psi", [0.5, np.pi], [(1.0, -0.8, np.pi / 2)], **kwargs)


def ll_result(**kwargs):
    desired = [0.5, 3 * np.pi / 4, 0.5, 0.5 * np.sqrt(2)]
    starts = [(0.8, -0.4, np.pi / 2), (0.8, -0.8, np.pi / 2)]
    return _synthetic("l-l", desired, starts, **kwargs)


# ---------------------------------------------------------------------------- helpers
def _lines_by_gid(fig, prefix):
    found = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            gid = line.get_gid()
            if gid and gid.startswith(prefix):
                found.setdefault(gid[len(prefix) :], []).append(np.asarray(line.get_ydata()))
    return found


def _labels(fig):
    return [ax.get_xlabel() for ax in fig.axes] + [ax.get_ylabel() for ax in fig.axes]


def _assert_png(path, min_size=(800, 300)):
    assert path.exists()
    with PIL_Image.open(path) as img:
        img.verify()
    with PIL_Image.open(path) as img:
        assert img.format == "PNG"
        assert img.size[0] >= min_size[0] and img.size[1] >= min_size[1]
        return img.size


# ---------------------------------------------------------------------------- plot_result
@pytest.mark.parametrize(
    ("make", "n_followers"), [(lpsi_result, 1), (ll_result, 2)], ids=["l-psi", "l-l"]
)
def test_plot_result_writes_png_with_three_panels(tmp_path, make, n_followers):
    result = make()
    path = tmp_path / "fig.png"
    fig = viz.plot_result(result, path)
    width, height = _assert_png(path)
    w_in, h_in = fig.get_size_inches()
    assert (width, height) == (round(w_in * viz.DPI), round(h_in * viz.DPI))
    # (a) one axis, (b) v and w, (c) distances and angles
    assert len(fig.axes) == 5
    titles = [ax.get_title(loc="left") for ax in fig.axes]
    assert [t[:3] for t in titles if t] == ["(a)", "(b)", "(c)"]
    labels = _labels(fig)
    for unit in ("(m)", "(s)", "(m/s)", "(rad/s)", "(rad)"):
        assert any(unit in label for label in labels), (unit, labels)
    assert "x (m)" in labels and "y (m)" in labels
    # paths: the leader plus each follower in panel (a), named by the shared legend
    xy = fig.axes[0]
    assert xy.get_aspect() == 1.0
    assert len(xy.get_lines()) == 1 + n_followers  # one path per robot
    assert xy.get_title(loc="left") == "(a) Paths of the robot centres"
    (legend,) = fig.legends
    entries = [t.get_text() for t in legend.get_texts()]
    robots = ["virtual leader", "follower j", "follower k"][: 1 + n_followers]
    assert entries[:-1] == robots
    assert entries[-1].startswith("formation at t = 0, ") and entries[-1].endswith(
        "20 s, links grey"
    )
    suptitle = fig.get_suptitle()
    assert result.name in suptitle and "d = 0.1 m" in suptitle and "mpc" in suptitle


@pytest.mark.parametrize("make", [lpsi_result, ll_result], ids=["l-psi", "l-l"])
def test_limit_lines_are_at_the_limits(make):
    fig = viz.plot_result(make())
    limits = _lines_by_gid(fig, "limit:")
    expected = {"v_min": 0.0, "v_max": 0.8, "w_min": -math.pi / 2, "w_max": math.pi / 2}
    assert set(limits) == set(expected)
    for key, y in expected.items():
        (ydata,) = limits[key]
        np.testing.assert_allclose(ydata, [y, y])
    # the v limits are on the v axis, the w limits on the w axis
    v_ax, w_ax = fig.axes[1], fig.axes[2]
    assert {ln.get_gid() for ln in v_ax.get_lines()} >= {"limit:v_min", "limit:v_max"}
    assert {ln.get_gid() for ln in w_ax.get_lines()} >= {"limit:w_min", "limit:w_max"}
    texts = " ".join(t.get_text() for ax in (v_ax, w_ax) for t in ax.texts)
    assert "0.8 m/s" in texts and "1.57 rad/s" in texts


def test_command_steps_extend_to_the_end():
    result = lpsi_result()
    fig = viz.plot_result(result)
    v_ax = fig.axes[1]
    (line,) = [ln for ln in v_ax.get_lines() if ln.get_label() == "follower j"]
    assert line.get_drawstyle() == "steps-post"
    x, y = line.get_xdata(), line.get_ydata()
    assert x[-1] == pytest.approx(result.times[-1])
    assert y[-1] == y[-2] == result.commands[-1, 0, 0]
    np.testing.assert_allclose(y[:-1], result.commands[:, 0, 0])


def test_desired_lines_at_desired_values_lpsi():
    result = lpsi_result()
    fig = viz.plot_result(result)
    desired = _lines_by_gid(fig, "desired:")
    assert set(desired) == {"l_ij", "psi_ij"}
    np.testing.assert_allclose(desired["l_ij"][0], [0.5, 0.5])
    np.testing.assert_allclose(desired["psi_ij"][0], [math.pi, math.pi])
    dist_ax, ang_ax = fig.axes[3], fig.axes[4]
    assert dist_ax.get_ylabel().endswith("(m)") and ang_ax.get_ylabel().endswith("(rad)")
    legend = [t.get_text() for t in dist_ax.get_legend().get_texts()]
    assert "$l_{ij}$" in legend and "$l_{ij}^d$ = 0.5 m" in legend
    legend = [t.get_text() for t in ang_ax.get_legend().get_texts()]
    assert r"$\psi_{ij}$" in legend and r"$\psi_{ij}^d$ = 3.14 rad" in legend


def test_desired_lines_at_desired_values_ll_share_equal_values():
    result = ll_result()
    fig = viz.plot_result(result)
    desired = _lines_by_gid(fig, "desired:")
    # l_ij^d = l_ik^d = 0.5 share one line
    assert set(desired) == {"l_ij,l_ik", "l_jk", "psi_ij"}
    np.testing.assert_allclose(desired["l_ij,l_ik"][0], [0.5, 0.5])
    np.testing.assert_allclose(desired["l_jk"][0], [0.5 * math.sqrt(2)] * 2)
    np.testing.assert_allclose(desired["psi_ij"][0], [3 * math.pi / 4] * 2)
    legend = [t.get_text() for t in fig.axes[3].get_legend().get_texts()]
    assert "$l_{ij}^d$ = $l_{ik}^d$ = 0.5 m" in legend
    assert {"$l_{ij}$", "$l_{ik}$", "$l_{jk}$"} <= set(legend)


def test_compare_draws_both_controllers(tmp_path):
    main = ll_result(controller="mpc")
    base = ll_result(controller="feedback-linearisation")
    base.follower_poses = base.follower_poses + 0.02
    fig = viz.plot_result(main, tmp_path / "cmp.png", compare=base)
    _assert_png(tmp_path / "cmp.png")
    (legend,) = fig.legends
    entries = [t.get_text() for t in legend.get_texts()]
    assert entries[-2:] == ["mpc", "feedback-linearisation"]
    styles = [h.get_linestyle() for h in legend.legend_handles[-2:]]
    assert styles[0] == "-" and styles[1] != "-"
    # both runs are drawn in every panel
    for ax in fig.axes:
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert any("feedback-linearisation" in label for label in labels), ax
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert "follower j (mpc)" in labels and "follower j (feedback-linearisation)" in labels
    # the comparison lines are thinner, dotted, and the same colour as the main ones
    lines = {ln.get_label(): ln for ln in fig.axes[1].get_lines()}
    solid, dotted = lines["follower k (mpc)"], lines["follower k (feedback-linearisation)"]
    assert solid.get_color() == dotted.get_color()
    assert dotted.get_linewidth() < solid.get_linewidth()
    assert dotted.get_linestyle() != "-"
    assert "mpc (solid) vs feedback-linearisation (dotted)" in fig.get_suptitle()


def test_one_line_style_per_meaning():
    """Leader solid black, baseline dotted, desired dashed grey: no two meanings share one."""
    from formation_mpc.plots import style

    assert style.LEADER_PATH["linestyle"] == "-" and style.LEADER_PATH["color"] == "black"
    styles = [style.COMPARE["linestyle"], style.DESIRED["linestyle"], style.LIMITS["linestyle"]]
    assert len({str(s) for s in styles}) == 3
    fig = viz.plot_result(lpsi_result(), compare=lpsi_result(controller="fl"))
    (leader,) = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "path:leader"]
    assert leader.get_linestyle() == "-"


def test_failed_run_shows_status_in_red():
    result = lpsi_result()
    result.status, result.reason = "failed", "solver diverged at step 42"
    fig = viz.plot_result(result, title="custom title")
    text = fig._suptitle
    assert text.get_text().startswith("custom title")
    assert "FAILED: solver diverged at step 42" in text.get_text()
    from matplotlib.colors import to_hex

    assert to_hex(text.get_color()) != "#000000"


def test_short_run_plot(tmp_path):
    result = lpsi_result(duration=0.6)
    path = tmp_path / "sub" / "short.png"
    fig = viz.plot_result(result, path=path)
    _assert_png(path)
    assert len(fig.axes) == 5


# ---------------------------------------------------------------------------- solver stats
def test_plot_solver_stats(tmp_path):
    result = lpsi_result()
    fig = viz.plot_solver_stats(result, tmp_path / "stats.png")
    _assert_png(tmp_path / "stats.png", min_size=(600, 300))
    assert len(fig.axes) == 2
    assert fig.axes[0].get_ylabel() == "solve time (ms)"
    assert fig.axes[1].get_ylabel() == "iterations per step"
    assert fig.axes[1].get_xlabel() == "time (s)"
    (solve,) = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "solve_ms"]
    np.testing.assert_allclose(solve.get_ydata()[:-1], result.diagnostics["solve_ms"])
    # solve times of 2-15 ms are far below the 200 ms interval: no budget line, but a note
    assert not _lines_by_gid(fig, "budget")
    assert "control interval 200 ms" in fig.axes[0].get_title(loc="right")


def test_plot_solver_stats_budget_line_and_partial_diagnostics():
    result = lpsi_result()
    k = len(result.commands)
    result.diagnostics = {"solve_ms": [150.0, 250.0] * (k // 2) + [""] * (k % 2)}
    fig = viz.plot_solver_stats(result)
    assert len(fig.axes) == 1
    (budget,) = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "budget"]
    np.testing.assert_allclose(budget.get_ydata(), [200.0, 200.0])
    assert f"exceeded at {k // 2} of" in fig.axes[0].get_title(loc="right")


def test_plot_solver_stats_without_diagnostics_raises():
    result = lpsi_result()
    result.diagnostics = {}
    with pytest.raises(ValueError, match="solve_ms"):
        viz.plot_solver_stats(result)
    result.diagnostics = {"solve_ms": [""] * 3, "status": ["ok"] * 3}
    with pytest.raises(ConfigurationError, match="no solver statistics") as info:
        viz.plot_solver_stats(result)
    assert info.value.field == "result"


def test_figures_and_animations_share_one_palette():
    from matplotlib.colors import to_hex

    from formation_mpc.plots import animate, scene, style

    for module in (viz, animate, scene):
        assert not hasattr(module, "_COLOURS")
    fig = viz.plot_result(ll_result())
    (ax_xy,) = [ax for ax in fig.axes if ax.get_title(loc="left").startswith("(a)")]
    drawn = {to_hex(ln.get_color()) for ln in ax_xy.get_lines()}
    assert {c.lower() for c in style.FOLLOWER_COLOURS[:2]} <= drawn


# ---------------------------------------------------------------------------- files, imports
def test_save_figure_is_atomic_and_leaves_no_temporary(tmp_path):
    fig = viz.plot_solver_stats(lpsi_result())
    dest = tmp_path / "out.png"
    dest.write_bytes(b"old")
    assert viz.save_figure(fig, dest) == dest
    _assert_png(dest, min_size=(100, 100))
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_save_figure_failure_keeps_old_file(tmp_path, monkeypatch):
    fig = viz.plot_solver_stats(lpsi_result())
    dest = tmp_path / "out.png"
    dest.write_bytes(b"old")

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        viz.save_figure(fig, dest)
    assert dest.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_state_label():
    assert viz.state_label("l_ij") == "$l_{ij}$"
    assert viz.state_label("psi_ij", desired=True) == r"$\psi_{ij}^d$"


def test_import_does_not_load_pyplot():
    code = (
        "import sys, formation_mpc.plots.figure; "
        "assert 'matplotlib.pyplot' not in sys.modules; "
        "assert 'matplotlib' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_plotting_does_not_load_pyplot():
    code = (
        "import sys; sys.path.insert(0, 'tests'); import test_viz; "
        "test_viz.viz.plot_result(test_viz.ll_result()); "
        "assert 'matplotlib.pyplot' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=_repo_root(), timeout=120)


def _repo_root():
    from pathlib import Path

    return Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------- teams
def team_result(n=12, *, duration=30.0, step=0.2, obstacles=(), safety_radius=0.3):
    """``n`` robots in a column behind a leader driving straight along x, in formation."""
    t = np.arange(0.0, duration + step / 2, step)
    leader = np.column_stack([0.3 * t, np.zeros_like(t), np.zeros_like(t)])
    names = [f"f{i + 1}" for i in range(n)]
    poses = np.stack(
        [
            np.column_stack([0.3 * t - 0.5 * (i + 1), np.zeros_like(t), np.zeros_like(t)])
            for i in range(n)
        ],
        axis=1,
    )
    links = [
        {"follower": name, "refs": ["leader" if i == 0 else names[i - 1]], "kind": "l-psi",
         "desired": [0.5, math.pi]}
        for i, name in enumerate(names)
    ]  # fmt: skip
    k = len(t) - 1
    return SimResult(
        name="synthetic-column",
        model="team",
        step=step,
        times=t,
        leader_poses=leader,
        leader_inputs=np.tile([0.3, 0.0], (len(t), 1)),
        follower_names=names,
        follower_poses=poses,
        commands=np.tile([0.3, 0.0], (k, n, 1)),
        state_names=[f"{c}_{i}" for i in range(n) for c in ("l", "psi")],
        angle_states=[False, True] * n,
        states=np.tile([0.5, math.pi], (len(t), n)),
        desired=np.tile([0.5, math.pi], n),
        limits=dict(LIMITS),
        diagnostics={
            "terminal_ok": [True] * k,
            "fallback": [""] * k,
            "min_separation": [0.5] * k,
            "min_clearance": [2.0] * k if obstacles else [math.inf] * k,
        },
        controller="team-mpc",
        state_followers=[i for i in range(n) for _ in range(2)],
        links=links,
        obstacles=[list(o) for o in obstacles],
        safety_radius=safety_radius,
    )


def _panel(fig, prefix):
    return [ax for ax in fig.axes if ax.get_title(loc="left").startswith(prefix)]


def test_every_robot_of_a_12_robot_team_has_its_own_colour_and_name():
    from matplotlib.colors import to_hex

    result = team_result(12)
    fig = viz.plot_result(result)
    (ax_xy,) = _panel(fig, "(a)")
    colours = {
        line.get_gid(): to_hex(line.get_color())
        for line in ax_xy.get_lines()
        if line.get_gid() and line.get_gid() != "path:leader"
    }
    assert len(colours) == 12 and len(set(colours.values())) == 12
    assert "#000000" not in colours.values()
    (legend,) = fig.legends
    entries = [t.get_text() for t in legend.get_texts()]
    assert entries[: 1 + 12] == ["virtual leader", *result.follower_names]
    # more than 8 robots: each name written by its final position, in its colour
    names = {t.get_gid(): t for t in ax_xy.texts if (t.get_gid() or "").startswith("name:")}
    assert sorted(names) == sorted(f"name:{n}" for n in result.follower_names)
    for name in result.follower_names:
        assert to_hex(names[f"name:{name}"].get_color()) == colours[f"path:{name}"]
    assert not [t for t in _panel(viz.plot_result(team_result(6)), "(a)")[0].texts
                if (t.get_gid() or "").startswith("name:")]  # fmt: skip


def test_warned_spans_are_shaded_on_every_time_panel_and_named_once():
    from formation_mpc.plots.warned import WARNED_LABEL

    result = team_result(12)
    result.warned_spans = [[5.0, 9.0], [20.0, 20.0]]
    fig = viz.plot_result(result)
    shaded = {id(ax): [p for p in ax.patches if p.get_gid() == "warned"] for ax in fig.axes}
    (ax_xy,) = _panel(fig, "(a)")
    assert not shaded[id(ax_xy)]  # not on the paths
    timed = [ax for ax in fig.axes if ax is not ax_xy]
    assert len(timed) == 5  # v, w, the two error panels, the separation
    for ax in timed:
        spans = shaded[id(ax)]
        assert len(spans) == 2, ax.get_ylabel()
        x0, x1 = sorted(p.get_x() for p in spans), sorted(p.get_x() + p.get_width() for p in spans)
        assert x0 == pytest.approx([5.0, 20.0]) and x1[0] == pytest.approx(9.0)
        assert x1[1] > 20.0  # a one-sample span is drawn as a visible sliver
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()].count(WARNED_LABEL) == 1
    plain = viz.plot_result(team_result(12))
    assert not [p for ax in plain.axes for p in ax.patches if p.get_gid() == "warned"]
    assert WARNED_LABEL not in [t.get_text() for t in plain.legends[0].get_texts()]


def test_robot_colours_are_distinct_for_large_teams():
    from formation_mpc.plots.style import FOLLOWER_COLOURS, robot_colours

    assert robot_colours(2) == list(FOLLOWER_COLOURS[:2])  # the paper's figures keep theirs
    for n in (7, 10, 12, 20, 35):
        assert len(set(robot_colours(n))) == n


@pytest.mark.parametrize("make", [lpsi_result, ll_result, lambda: team_result(5)])
def test_three_formation_snapshots_with_links(make):
    result = make()
    fig = viz.plot_result(result)
    (ax_xy,) = _panel(fig, "(a)")
    darts = {c.get_gid(): c for c in ax_xy.collections if (c.get_gid() or "").startswith("snap")}
    assert sorted(g for g in darts if not g.endswith(":links")) == [
        "snapshot:0",
        "snapshot:1",
        "snapshot:2",
    ]
    n_robots = 1 + len(result.follower_names)
    n_refs = 1 if result.model == "l-psi" else (3 if result.model == "l-l" else 5)
    for n in range(3):
        assert len(darts[f"snapshot:{n}"].get_paths()) == n_robots
        assert len(darts[f"snapshot:{n}:links"].get_segments()) == n_refs
    times = [t.get_text() for t in ax_xy.texts if t.get_gid() == "snapshot-time"]
    assert times[0] == "t = 0 s" and times[-1] == f"t = {result.times[-1]:.3g} s"


def test_snapshots_in_between_are_far_from_start_and_end():
    from formation_mpc.plots.paths import snapshot_samples

    result = lpsi_result()  # 1.6 laps of a circle
    first, mid, last = snapshot_samples(result)
    assert (first, last) == (0, len(result.times) - 1)
    xy = result.leader_poses[:, :2]
    far = np.minimum(np.hypot(*(xy - xy[0]).T), np.hypot(*(xy - xy[-1]).T))
    assert far[mid] == pytest.approx(far.max()) and far[mid] > 1.0


def test_separation_panel_for_teams_only():
    fig = viz.plot_result(team_result(4, obstacles=[(5.0, 1.0, 0.3)]))
    sep = _panel(fig, "(d)")
    assert len(sep) == 1
    bounds = _lines_by_gid(fig, "bound:")
    np.testing.assert_allclose(bounds["min_separation"][0], [0.3, 0.3])
    # the obstacles' clearance: half the safety radius (a robot counts as a disc that size)
    np.testing.assert_allclose(bounds["min_clearance"][0], [0.15, 0.15])
    assert any("safety radius 0.3 m" in t.get_text() for t in sep[0].get_legend().get_texts())
    assert len(_panel(viz.plot_result(team_result(4)), "(d)")) == 1
    assert not _lines_by_gid(viz.plot_result(team_result(4)), "bound:min_clearance")
    for make in (lpsi_result, ll_result):
        fig = viz.plot_result(make())
        assert not _panel(fig, "(d)") and len(fig.axes) == 5


def test_error_floor_is_stated():
    fig = viz.plot_result(team_result(6))
    notes = [ax.get_title(loc="right") for ax in fig.axes]
    assert any("errors below 1e-06" in n and "drawn at 1e-06" in n for n in notes)


def test_inset_on_a_small_transient():
    from formation_mpc.plots.paths import INSET_SPAN, TRANSIENT_SHARE, transient_box

    # a column on a 9 m straight line: the first 20% covers 1.8 m + the column's length
    result = team_result(2, duration=60.0)
    box = transient_box(result)
    assert box is not None
    x0, x1, _, _ = box
    early = result.times <= TRANSIENT_SHARE * result.times[-1]
    assert x0 <= result.follower_poses[early, :, 0].min()
    assert x1 >= result.leader_poses[early, 0].max()
    (ax_xy,) = _panel(viz.plot_result(result), "(a)")
    (inset,) = [ax for ax in ax_xy.child_axes if ax.get_gid() == "inset"]
    assert inset.get_xlim() == pytest.approx((x0, x1))
    # the paper's circle: the transient spans the whole view, no inset
    assert transient_box(lpsi_result()) is None
    assert not _panel(viz.plot_result(lpsi_result()), "(a)")[0].child_axes
    # a 12-robot column is 6 m long: its transient is a third of the view
    long = team_result(12, duration=60.0)
    assert transient_box(long) is None and INSET_SPAN == 0.25


def test_warnings_are_a_red_line_under_the_title():
    from matplotlib.colors import to_hex

    result = team_result(3)
    result.diagnostics["min_separation"] = [0.5] * 62 + [0.226] * (len(result.commands) - 62)
    result.follower_poses[62:, 2, 0] = result.follower_poses[62:, 1, 0] - 0.226
    fig = viz.plot_result(result)
    (line,) = [t for t in fig.texts if t.get_gid() == "warnings"]
    assert line.get_text().startswith("warnings: safety radius 0.3 m breached at 12.4 s")
    assert "f2-f3 0.226 m" in line.get_text()
    assert to_hex(line.get_color()) == style_failed()
    assert to_hex(fig._suptitle.get_color()) == "#000000"  # the title itself stays black
    assert not [t for t in viz.plot_result(team_result(3)).texts if t.get_gid() == "warnings"]


def style_failed():
    from matplotlib.colors import to_hex

    from formation_mpc.plots.style import FAILED

    return to_hex(FAILED)


def test_inset_on_the_obstacle_passage_when_the_transient_needs_none():
    from pathlib import Path

    from formation_mpc.plots.paths import passage_box, transient_box
    from formation_mpc.results.files import load_result

    result = load_result(Path(__file__).parent / "golden" / "data" / "team-obstacle-gap")
    assert transient_box(result) is None
    box, k = passage_box(result)
    clearance = np.asarray(result.diagnostics["min_clearance"], dtype=float)
    assert k == int(np.argmin(clearance))
    x0, x1, y0, y1 = box
    for x, y, _ in result.obstacles:
        assert x0 < x < x1 and y0 < y < y1  # both sides of the gap are in view
    (ax_xy,) = _panel(viz.plot_result(result), "(a)")
    (inset,) = ax_xy.child_axes
    assert any(t.get_text().startswith("closest to an obstacle") for t in inset.texts)
    assert passage_box(lpsi_result()) is None  # no obstacles


def test_a_desired_value_four_links_share_is_named_briefly_and_the_layout_holds(tmp_path):
    # Four links at 0.5 m: one dashed line, named by its first and last states and how many
    # share it. The full chain of names was wider than panel (c), and the layout collapsed.
    import warnings

    fig = viz.plot_result(team_result(4, obstacles=[(5.0, 1.0, 0.3)]))
    dist_ax = _panel(fig, "(c)")[0]
    (angle_ax,) = [ax for ax in fig.axes if ax.get_ylabel() == "angle (rad)"]
    texts = [t.get_text() for t in dist_ax.get_legend().get_texts()]
    (desired,) = [t for t in texts if " ... " in t]
    assert desired.endswith("(4) = 0.5 m") and desired.count("=") == 1
    assert len(_lines_by_gid(fig, "desired:")) == 2  # one for the distances, one for the angles
    assert any("(4) = 3.14 rad" in t.get_text() for t in angle_ax.get_legend().get_texts())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "constrained_layout not applied" is a UserWarning
        viz.save_figure(fig, tmp_path / "team4.png")
    _assert_png(tmp_path / "team4.png")


# ---------------------------------------------------------------------------- runs too short
def _steps(result, k, samples=None):
    """``result`` cut to ``k`` control steps (``k + 1`` samples), with certificate columns."""
    import dataclasses

    n = k + 1 if samples is None else samples
    return dataclasses.replace(
        result,
        times=result.times[:n],
        leader_poses=result.leader_poses[:n],
        leader_inputs=result.leader_inputs[:n],
        follower_poses=result.follower_poses[:n],
        states=result.states[:n],
        commands=result.commands[:k],
        diagnostics={
            "cost": [0.5] * k,
            "stage_integral": [0.01] * k,
            "bound_cost": [0.6] * k,
            "decrease_tolerance": [""] * k,
            "certified": [""] * k,
            "uncertified_cause": [""] * k,
        },
    )


def test_a_run_without_samples_is_refused_before_drawing(tmp_path):
    from formation_mpc.plots.certificate import plot_certificate

    empty = _steps(lpsi_result(duration=1.0), 0, samples=0)
    for draw in (viz.plot_result, plot_certificate):
        with pytest.raises(ConfigurationError, match="no samples to draw") as info:
            draw(empty, tmp_path / "f.png")
        assert info.value.field == "result"
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("steps", [0, 1])
def test_certificate_of_a_run_too_short_to_check_a_step_is_drawn(tmp_path, steps):
    # One step: no margin to check yet, so the margin panel's log axis had no data and
    # matplotlib refused it ("Data cannot be log-scaled"); no step: the cost panel too.
    from formation_mpc.plots.certificate import plot_certificate

    result = _steps(lpsi_result(duration=1.0), steps)
    fig = plot_certificate(result, tmp_path / "c.png")
    _assert_png(tmp_path / "c.png", min_size=(600, 400))
    notes = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any("no step checked" in t for t in notes)
    assert any("no step of the run has a cost" in t for t in notes) == (steps == 0)
