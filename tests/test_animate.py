"""Animations: frame plan, desired slots, GIF and MP4 writing, lazy imports."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
PIL_Image = pytest.importorskip("PIL.Image")
PIL_ImageSequence = pytest.importorskip("PIL.ImageSequence")

from formation_mpc.core.errors import ConfigurationError  # noqa: E402
from formation_mpc.plots import animate  # noqa: E402
from formation_mpc.results import SimResult  # noqa: E402

D = 0.1
LIMITS = {"v_min": 0.0, "v_max": 0.8, "w_max": math.pi / 2, "d": D}


def _rot(th):
    return np.array([math.cos(th), math.sin(th)])


def formation_result(*, duration=4.0, step=0.2, safety_radius=0.3, obstacles=None):
    """A rigid formation in perfect shape: every hand point exactly on its slot.

    The leader drives a circle; every robot keeps the leader's heading. ``j`` follows the
    leader by l-psi, ``k`` follows the leader and ``j`` by l-l, ``m`` follows ``j`` by l-psi.
    """
    t = np.arange(0.0, duration + step / 2, step)
    th = 0.4 * t + math.pi / 2
    leader = np.column_stack([np.cos(0.4 * t), np.sin(0.4 * t), th])
    # hand points in the leader's frame (fixed, since all headings are equal)
    rel = {"j": (0.5, 3 * math.pi / 4), "k": (0.5, -3 * math.pi / 4), "m": (0.9, 2.8)}
    poses = {}
    for name, (dist, psi) in rel.items():
        hand = leader[:, :2] + dist * np.column_stack([np.cos(th + psi), np.sin(th + psi)])
        centre = hand - D * np.column_stack([np.cos(th), np.sin(th)])
        poses[name] = np.column_stack([centre, th])
    hand_k0 = poses["k"][0, :2] + D * _rot(th[0])
    l_ik = float(np.hypot(*(hand_k0 - leader[0, :2])))
    l_jk = float(np.hypot(*(hand_k0 - poses["j"][0, :2])))
    # m's l-psi from j's centre: distance and bearing of m's hand relative to j's heading
    hand_m0 = poses["m"][0, :2] + D * _rot(th[0])
    rel_m = hand_m0 - poses["j"][0, :2]
    l_jm = float(np.hypot(*rel_m))
    psi_jm = float(math.atan2(rel_m[1], rel_m[0]) - th[0])
    links = [
        {"follower": "j", "refs": ["leader"], "kind": "l-psi", "desired": list(rel["j"])},
        {"follower": "k", "refs": ["leader", "j"], "kind": "l-l", "desired": [l_ik, l_jk]},
        {"follower": "m", "refs": ["j"], "kind": "l-psi", "desired": [l_jm, psi_jm]},
    ]
    names = ["j", "k", "m"]
    n_cmd = len(t) - 1
    return SimResult(
        name="synthetic-team",
        model="team",
        step=step,
        times=t,
        leader_poses=leader,
        leader_inputs=np.tile([0.4, 0.4], (len(t), 1)),
        follower_names=names,
        follower_poses=np.stack([poses[n] for n in names], axis=1),
        commands=np.zeros((n_cmd, len(names), 2)),
        state_names=["l_ij"],
        angle_states=[False],
        states=np.zeros((len(t), 1)),
        desired=np.zeros(1),
        limits=dict(LIMITS),
        controller="mpc",
        links=links,
        obstacles=[[0.0, 0.0, 0.3]] if obstacles is None else obstacles,
        safety_radius=safety_radius,
    )


def _hands(result, k):
    p = result.follower_poses[k]
    return p[:, :2] + D * np.column_stack([np.cos(p[:, 2]), np.sin(p[:, 2])])


def _frames(path):
    with PIL_Image.open(path) as im:
        return [f.copy() for f in PIL_ImageSequence.Iterator(im)], im.size


# ---------------------------------------------------------------------------- desired slots
def test_slots_in_perfect_formation_are_the_hand_points():
    result = formation_result()
    for k in (0, 7, len(result.times) - 1, -1):
        np.testing.assert_allclose(animate.desired_slots(result, k), _hands(result, k), atol=1e-9)


def test_slot_of_circles_that_do_not_meet_is_nan():
    result = formation_result()
    result.links[1]["desired"] = [0.1, 0.1]  # leader and j are further apart than 0.2 m
    slots = animate.desired_slots(result, 3)
    assert np.isnan(slots[1]).all()
    assert np.isfinite(slots[[0, 2]]).all()


def _k_on_its_mirror_image(result, k):
    """Move k's hand across the line leader-j, onto the mirror image of its slot."""
    a, b = result.leader_poses[k, :2], result.follower_poses[k, 0, :2]
    hand = _hands(result, k)[1]
    u = (b - a) / np.hypot(*(b - a))
    foot = a + np.dot(hand - a, u) * u
    mirror = 2 * foot - hand
    th = result.follower_poses[k, 1, 2]
    result.follower_poses[k, 1, :2] = mirror - D * _rot(th)
    return hand, mirror


def test_ll_slot_of_the_paper_model_is_the_intersection_nearest_the_hand():
    # The paper's l-l model holds no side: the slot flips with the hand to the mirror.
    result = formation_result()
    result.model = "l-l"
    _, mirror = _k_on_its_mirror_image(result, 5)
    np.testing.assert_allclose(animate.desired_slots(result, 5)[1], mirror, atol=1e-9)


def test_ll_slot_of_a_team_is_on_the_side_its_controller_holds():
    # A team's l-l follower is driven to its slot's side (patterns.slot_sides), wherever its
    # hand is: on the mirror image, the slot drawn is still the one it is driven to.
    result = formation_result()
    slot, _ = _k_on_its_mirror_image(result, 5)
    np.testing.assert_allclose(animate.desired_slots(result, 5)[1], slot, atol=1e-9)


def test_paper_ll_run_without_links_uses_its_model():
    result = formation_result()
    j, k = result.links[0]["desired"], result.links[1]["desired"]
    result.model, result.links = "l-l", []
    result.follower_names = ["j", "k"]
    result.follower_poses = result.follower_poses[:, :2]
    result.desired = np.array([*j, *k])
    np.testing.assert_allclose(animate.desired_slots(result, 4), _hands(result, 4), atol=1e-9)


# ---------------------------------------------------------------------------- frame plan
def test_frame_indices():
    idx, stride = animate.frame_indices(21, 0.2, max_frames=8)
    assert stride == 3 and idx.tolist() == [0, 3, 6, 9, 12, 15, 18, 20]
    idx, stride = animate.frame_indices(201, 0.2, fps=10, speedup=4)
    assert stride == 2 and len(idx) == 101
    idx, stride = animate.frame_indices(201, 0.2, fps=10, speedup=4, max_frames=50)
    assert len(idx) <= 50 and idx[0] == 0 and idx[-1] == 200
    idx, _ = animate.frame_indices(11, 0.2, max_frames=400)
    assert idx.tolist() == list(range(11))


# ---------------------------------------------------------------------------- GIF
def test_gif_frames_and_size(tmp_path):
    result = formation_result()
    info = animate.animate_result(result, tmp_path / "sub" / "run.gif", dpi=50, max_frames=8)
    out = info.path
    assert out == tmp_path / "sub" / "run.gif" and out.is_file()
    assert info.format == "gif" and info.frames == 8
    frames, size = _frames(out)
    assert len(frames) == 8
    assert size[0] == 400 and 150 < size[1] < 500
    assert all(f.size == size for f in frames)
    # frames differ (the robots move), and nothing is left behind in the folder
    assert frames[0].convert("RGB").tobytes() != frames[-1].convert("RGB").tobytes()
    assert [p.name for p in out.parent.iterdir()] == ["run.gif"]


@pytest.mark.parametrize(
    "kwargs", [{"trail": 0.0}, {"trail": 1.0, "speedup": 2.0}, {"trail": None, "fps": 25}]
)
def test_gif_options(tmp_path, kwargs):
    result = formation_result(safety_radius=None, obstacles=[])
    out = animate.animate_result(result, tmp_path / "run.gif", dpi=40, max_frames=5, **kwargs)
    frames, _ = _frames(out.path)
    assert len(frames) == 5


def test_gif_of_a_simulated_run(tmp_path):
    from formation_mpc.results.files import load_result, write_run
    from formation_mpc.scenarios import load_scenario
    from formation_mpc.scenarios.simulation import simulate

    run = simulate(load_scenario("paper-fig2").replace({"duration": 4.0}))
    write_run(run, tmp_path / "res")
    result = load_result(tmp_path / "res")
    out = animate.animate_result(result, tmp_path / "fig2.gif", dpi=40, max_frames=20)
    frames, _ = _frames(out.path)
    assert len(frames) == len(
        animate.frame_indices(len(result.times), result.step, max_frames=20)[0]
    )


@pytest.mark.parametrize(
    "kwargs", [{"fps": 0}, {"speedup": -1.0}, {"trail": -2.0}, {"max_frames": 1}, {"dpi": 5}]
)
def test_bad_options_name_the_option(tmp_path, kwargs):
    with pytest.raises(ConfigurationError) as info:
        animate.animate_result(formation_result(), tmp_path / "x.gif", **kwargs)
    assert isinstance(info.value, ValueError)
    assert info.value.field == next(iter(kwargs))
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------- MP4
def test_mp4_without_ffmpeg_raises(tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    with pytest.raises(RuntimeError, match=r"ffmpeg is missing.*\.gif"):
        animate.animate_result(formation_result(), tmp_path / "run.mp4")
    assert not list(tmp_path.iterdir())


def test_mp4_pipes_raw_frames_to_ffmpeg(tmp_path, monkeypatch):
    """A stand-in ffmpeg records the size it was told and the bytes it was sent."""
    fake = tmp_path / "ffmpeg"
    fake.write_text(
        f"#!{sys.executable}\n"
        "import sys\n"
        "args = sys.argv[1:]\n"
        "n = len(sys.stdin.buffer.read())\n"
        "open(args[-1], 'w').write(f\"{args[args.index('-s') + 1]} {n}\")\n"
    )
    fake.chmod(0o755)
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: str(fake))
    out = animate.animate_result(
        formation_result(), tmp_path / "run.mp4", dpi=40, fps=5, max_frames=6
    ).path
    size, n = out.read_text().split()
    w, h = map(int, size.split("x"))
    assert w == 320
    assert int(n) == w * h * 4 * (6 + 5 - 1)  # 6 frames, the last held for 1 s at 5 fps


def test_mp4_ffmpeg_failure_is_a_runtime_error(tmp_path, monkeypatch):
    fake = tmp_path / "ffmpeg"
    fake.write_text(f"#!{sys.executable}\nimport sys\nsys.stderr.write('no codec')\nsys.exit(3)\n")
    fake.chmod(0o755)
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: str(fake))
    with pytest.raises(RuntimeError, match="no codec"):
        animate.animate_result(formation_result(), tmp_path / "run.mp4", dpi=40, max_frames=3)
    assert [p.name for p in tmp_path.iterdir()] == ["ffmpeg"]


# ---------------------------------------------------------------------------- imports
def test_animating_does_not_load_pyplot(tmp_path):
    code = (
        "import sys, formation_mpc.plots.animate; "
        "assert 'matplotlib' not in sys.modules; "
        "sys.path.insert(0, 'tests'); import test_animate; "
        f"test_animate.animate.animate_result(test_animate.formation_result(), "
        f"{str(tmp_path / 'a.gif')!r}, dpi=40, max_frames=3); "
        "assert 'matplotlib.pyplot' not in sys.modules"
    )
    subprocess.run(
        [sys.executable, "-c", code],
        check=True,
        cwd=Path(__file__).resolve().parents[1],
        timeout=120,
    )


# ---------------------------------------------------------------------------- slow playback
@pytest.mark.parametrize("speedup", [1e-9, 0.001, 0.0199])
def test_a_speedup_whose_frames_would_last_beyond_10_s_is_refused(tmp_path, speedup):
    # 21 samples of 0.2 s: every sample a frame, so a frame covers 0.2 s and 0.02x shows it
    # for 10 s. Below that, 1e-9 overflowed Pillow's GIF duration; 0.001 wrote 0.005 fps.
    with pytest.raises(ConfigurationError) as info:
        animate.animate_result(formation_result(), tmp_path / "x.gif", dpi=40, speedup=speedup)
    assert info.value.field == "speedup"
    assert "allowed: 0.02 <= speedup < inf" in info.value.problem
    assert "at most 10 s" in str(info.value) or "the 10 s allowed" in str(info.value)
    assert not list(tmp_path.iterdir())


def test_the_slowest_speedup_allowed_follows_the_frame_stride():
    from formation_mpc.plots.timing import MAX_FRAME_MS, frame_plan, slowest_speedup

    assert slowest_speedup(21, 0.2) == pytest.approx(0.02)
    assert slowest_speedup(2001, 0.2, max_frames=401) == pytest.approx(0.1)  # stride 5
    for n, step, frames in [(21, 0.2, 400), (2001, 0.2, 401), (1001, 0.05, 30)]:
        slowest = slowest_speedup(n, step, max_frames=frames)
        for speedup in (slowest, slowest * 1.0004, slowest * 1.3):
            for gif in (True, False):
                plan = frame_plan(n, step, speedup=speedup, max_frames=frames, gif=gif)
                assert plan.frame_ms <= MAX_FRAME_MS


def test_the_slowest_speedup_allowed_writes_10_s_frames(tmp_path):
    info = animate.animate_result(
        formation_result(duration=0.4), tmp_path / "x.gif", dpi=20, speedup=0.02
    )
    assert info.fps == pytest.approx(0.1)
    with PIL_Image.open(info.path) as im:
        assert im.info["duration"] == 10_000


@pytest.mark.parametrize("fps", [0.001, 0.05, 1e-300])
def test_a_frame_rate_below_one_frame_in_10_s_is_refused(tmp_path, fps):
    # fps 0.001 overflowed Pillow's GIF duration too
    with pytest.raises(ConfigurationError, match=r"at least 0\.1") as info:
        animate.animate_result(formation_result(), tmp_path / "x.gif", dpi=40, fps=fps)
    assert info.value.field == "fps"
    assert not list(tmp_path.iterdir())


def test_animate_command_refuses_a_tiny_speedup_with_exit_2(tmp_path, capsys, monkeypatch):
    from formation_mpc import cli

    monkeypatch.setattr(cli, "load_result", lambda folder: formation_result())
    out = tmp_path / "a.gif"
    code = cli.main(["animate", str(tmp_path), "--speedup", "1e-9", "--out", str(out), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: speedup: 1e-09 would show a frame")
    assert "allowed: 0.02 <= speedup < inf" in err[0] and "internal error" not in err[0]
    assert not out.exists()


def test_animate_command_refuses_an_out_name_that_disagrees_with_mp4(tmp_path, capsys):
    from formation_mpc import cli

    # it used to write a.mp4 in place of the a.gif asked for
    out = tmp_path / "a.gif"
    assert cli.main(["animate", str(tmp_path), "--out", str(out), "--mp4", "--quiet"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"error: animate: --out {out} and --mp4 disagree"), line
    assert not list(tmp_path.iterdir())
