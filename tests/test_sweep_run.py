"""Running studies: the table, resumption, Dask against the serial loop, the command, figures."""

import argparse
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from formation_mpc.apps.sweep import add_sweep_parser, run_study
from formation_mpc.plots.study import axis_label, plot_heatmaps, plot_region, plot_share
from formation_mpc.sweeps import TIMING_COLUMNS, read_columns, share_estimate
from formation_mpc.sweeps import engine as engine_module
from formation_mpc.sweeps.table import read_rows

STUDY = """\
base: paper-fig2
controllers: [mpc, fl]
duration: 2.0
axes:
  formation.l_ij: {values: [0.4, 0.5]}
  start:
    relative:
      x: {values: [-0.6, 0.6]}
      y: {linspace: {start: -0.3, stop: 0.3, num: 2}}
"""


def write_study(tmp_path, text=STUDY, name="small.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def comparable(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


def cli(argv):
    parser = argparse.ArgumentParser(prog="formation-mpc")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", required=True)
    add_sweep_parser(sub, common)
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small study run serially, uninterrupted."""
    tmp = tmp_path_factory.mktemp("reference")
    summary = run_study(write_study(tmp), serial=True, out=tmp / "out", quiet=True, plot=False)
    return summary, read_rows(summary.table)


def test_table_has_one_sorted_row_per_cell_and_controller(reference):
    summary, rows = reference
    assert summary.rows == len(rows) == 2 * 2 * 2 * 2 and summary.failed == 0
    keys = [(r["cell_id"], r["controller"]) for r in rows]
    assert keys == sorted(keys) and len(set(keys)) == len(keys)
    first = rows[0]
    assert list(first)[:4] == ["formation.l_ij", "start_x", "start_y", "start_theta"]
    for col in (
        "settled",
        "settling_time",
        "closed_loop_cost",
        "final_distance_error",
        "max_angle_error",
        "fallbacks",
        "solve_ms_median",
        "iterations_max",
        "min_separation",
        "wall_s",
        "status",
    ):
        assert col in first
    assert {r["controller"] for r in rows} == {"mpc", "fl"}
    assert all(r["min_separation"] is None for r in rows)  # not a team
    assert all(r["iterations_max"] is None for r in rows if r["controller"] == "fl")
    assert all(r["steps"] == 10 for r in rows)


def test_rerun_skips_everything(reference, tmp_path):
    summary, rows = reference
    again = run_study(
        summary.table.parent.parent / "small.yaml",
        serial=True,
        out=summary.out_dir,
        quiet=True,
        plot=False,
    )
    assert again.ran == 0 and again.skipped == again.rows == len(rows)
    assert read_rows(again.table) == rows  # untouched, timings included


def test_interrupted_then_resumed_equals_uninterrupted(reference, tmp_path):
    _, expected = reference
    path = write_study(tmp_path)
    out = tmp_path / "out"
    seen = []

    def stop_after_two(units, rows):
        seen.append(len(rows))
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as info:
        run_study(
            path,
            serial=True,
            out=out,
            quiet=True,
            plot=False,
            batch_size=3,
            on_batch=stop_after_two,
        )
    kept = read_rows(out / "table.parquet")
    assert len(kept) == 6  # the two finished batches, merged on the way out
    # and the interrupt says so, for the closing line
    assert str(info.value) == f"6 of {len(expected)} rows are in {out / 'table.parquet'}"
    resumed = run_study(path, serial=True, out=out, quiet=True, plot=False, batch_size=3)
    assert resumed.skipped == 6 and resumed.ran == len(expected) - 6
    assert comparable(read_rows(resumed.table)) == comparable(expected)
    assert not (out / "parts").exists()


def test_parts_left_by_a_killed_run_are_merged(reference, tmp_path):
    summary, expected = reference
    out = tmp_path / "out"
    (out / "parts").mkdir(parents=True)
    shutil.copy(summary.table, out / "parts" / "0123456789abcdef.parquet")  # no table yet
    shutil.copy(summary.out_dir / "study.json", out)  # written before the first batch
    resumed = run_study(write_study(tmp_path), serial=True, out=out, quiet=True, plot=False)
    assert resumed.ran == 0 and resumed.skipped == len(expected)
    assert read_rows(resumed.table) == expected
    assert not (out / "parts").exists()


def test_checking_many_cells_is_announced(reference, monkeypatch):
    from formation_mpc.sweeps import cells as cells_module

    summary, _ = reference
    monkeypatch.setattr(cells_module, "PROGRESS_MIN_CELLS", 8)  # as if it were a large study
    lines = []
    run_study(
        summary.out_dir.parent / "small.yaml",
        serial=True,
        out=summary.out_dir,
        plot=False,
        echo=lines.append,
    )
    assert lines[:2] == [
        "checking 8 cells before running any",
        "small: 8 cells x mpc, fl, all valid",
    ]


def test_local_cluster_gives_the_serial_rows(reference, tmp_path):
    _, expected = reference
    summary = run_study(
        write_study(tmp_path), workers=2, out=tmp_path / "out", quiet=True, plot=False, batch_size=3
    )
    assert summary.ran == len(expected)
    assert comparable(read_rows(summary.table)) == comparable(expected)


def test_another_base_in_the_same_folder_is_refused(reference, tmp_path):
    summary, _ = reference
    other = write_study(tmp_path, STUDY.replace("duration: 2.0", "duration: 4.0"))
    assert (
        cli(
            ["sweep", str(other), "--serial", "--quiet", "--no-plot", "--out", str(summary.out_dir)]
        )
        == 2
    )


def snapshot(folder):
    """Every file of a folder with its bytes."""
    return {p: p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(
    ("spoil", "problem"),
    [
        (lambda meta: meta.write_text('{"base": '), "not readable (Expecting value"),
        (lambda meta: meta.unlink(), "missing, but"),
        (lambda meta: meta.write_text("[]"), "records no fingerprint"),
    ],
    ids=["corrupt", "missing", "no-fingerprint"],
)
@pytest.mark.parametrize("rows_in", ["table", "parts"])
def test_rows_without_a_readable_study_json_are_refused(
    reference, tmp_path, capsys, spoil, problem, rows_in
):
    summary, _ = reference
    out = tmp_path / "out"
    shutil.copytree(summary.out_dir, out)
    if rows_in == "parts":  # as a killed run leaves them
        (out / "parts").mkdir()
        (out / "table.parquet").rename(out / "parts" / "0123456789abcdef.parquet")
    spoil(out / "study.json")
    before = snapshot(out)
    other = write_study(tmp_path, STUDY.replace("duration: 2.0", "duration: 4.0"))
    assert cli(["sweep", str(other), "--serial", "--quiet", "--no-plot", "--out", str(out)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"error: {out / 'study.json'}: {problem}")
    assert "restore it, or delete the folder (or give another --out) to start afresh" in line
    assert snapshot(out) == before  # nothing deleted, nothing rewritten


@pytest.mark.parametrize("where", ["table.parquet", "parts/0123456789abcdef.parquet"])
def test_an_unreadable_table_is_refused(reference, tmp_path, capsys, where):
    summary, _ = reference
    out = tmp_path / "out"
    shutil.copytree(summary.out_dir, out)
    bad = out / where
    bad.parent.mkdir(exist_ok=True)
    bad.write_bytes(b"PAR1 not a table")
    before = snapshot(out)
    path = write_study(tmp_path)
    assert cli(["sweep", str(path), "--serial", "--quiet", "--no-plot", "--out", str(out)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"error: {bad}: not a readable Parquet table (")
    assert line.endswith("delete it to run its rows again, or give another --out")
    assert snapshot(out) == before


@pytest.mark.parametrize(
    ("axes", "message"),
    [
        (
            "axes: {formation.l_ij: {linspace: {start: 0.4, stop: 0.5, num: 1000000000}}}",
            "axes.'formation.l_ij'.linspace.num: at most 100000 values, got 1000000000",
        ),
        (
            "axes:\n"
            + "".join(
                f"  {k}: {{linspace: {{start: 0.4, stop: 0.5, num: 1000}}}}\n"
                for k in ("formation.l_ij", "robot.d", "mpc.horizon")
            ),
            "axes: 1000000000 cells (1000 x 1000 x 1000), at most 100000",
        ),
        (
            "samples: {method: lhs, n: 100000000, axes: {start.x: {low: -1, high: 1}}}",
            "samples.n: at most 100000 samples, got 100000000",
        ),
        (
            "samples: {method: lhs, n: 2, seed: -1, axes: {start.x: {low: -1, high: 1}}}",
            "samples.seed: must be a whole number >= 0, got -1",
        ),
    ],
    ids=["linspace-num", "cells", "samples-n", "seed"],
)
def test_bad_sizes_and_seeds_name_the_file_and_field(tmp_path, capsys, axes, message):
    path = write_study(tmp_path, f"base: paper-fig2\n{axes}\n", name="big.yaml")
    assert cli(["sweep", str(path), "--serial", "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.splitlines() == [f"error: {path}: {message}"]
    assert not (tmp_path / "o").exists()


def test_command_exit_codes(tmp_path, capsys, monkeypatch):
    bad = write_study(
        tmp_path, "base: paper-fig2\naxes: {mpc.horizon: {values: [0.3]}}\n", name="bad.yaml"
    )
    assert cli(["sweep", str(bad), "--serial", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {bad}: cell {{mpc.horizon: 0.3}}: mpc.step:")

    good = write_study(tmp_path, STUDY.replace("[0.4, 0.5]", "[0.5]"), name="good.yaml")

    def sweep(out, *extra):
        return cli(["sweep", str(good), "--serial", "--quiet", "--no-plot", *extra, "--out", out])

    assert sweep(str(tmp_path / "good"), "--csv") == 0
    out = capsys.readouterr().out
    assert "8 rows (8 run now, 0 already done, 0 failed)" in out
    assert (tmp_path / "good" / "table.csv").read_text().startswith('"formation.l_ij",')

    real = engine_module.simulate

    def sometimes_fails(scenario, controller, **kw):
        if getattr(controller, "name", "") == "fl":
            raise RuntimeError("boom")
        return real(scenario, controller, **kw)

    monkeypatch.setattr(engine_module, "simulate", sometimes_fails)
    assert sweep(str(tmp_path / "failing")) == 1
    rows = read_rows(tmp_path / "failing" / "table.parquet")
    failed = [r for r in rows if r["status"] == "error"]
    assert len(failed) == 4 and all("RuntimeError: boom" in r["reason"] for r in failed)
    monkeypatch.setattr(engine_module, "simulate", real)  # a rerun retries those rows only
    assert sweep(str(tmp_path / "failing")) == 0
    assert "8 rows (4 run now, 4 already done, 0 failed)" in capsys.readouterr().out


def test_figures_from_the_table(reference, tmp_path):
    summary, _ = reference
    columns = read_columns(summary.table)
    assert columns["settled"].dtype == bool and columns["start_x"].dtype == float
    plot_region(columns, tmp_path / "region.png")
    plot_heatmaps(columns, "start_x", "formation.l_ij", tmp_path / "heat.png")
    shares = [
        share_estimate(c, columns["settled"][columns["controller"] == c].tolist())
        for c in ("mpc", "fl")
    ]
    plot_share(shares, tmp_path / "share.png")
    for name in ("region.png", "heat.png", "share.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"


def test_axis_labels_carry_units():
    assert axis_label("mpc.horizon") == "mpc.horizon (s)"
    assert axis_label("robot.d") == "robot.d (m)"
    assert axis_label("formation.psi_ij") == "formation.psi_ij (rad)"
    assert axis_label("start_x") == "start x in the leader's frame (m)"
    assert axis_label("mpc.solver") == "mpc.solver"


def test_share_estimate_counts_settled_rows():
    e = share_estimate("mpc", [True] * 5 + [False] * 5)
    assert (e.k, e.n, e.share) == (5, 10, 0.5)
    assert math.isclose(e.low, 0.1871, abs_tol=1e-4) and math.isclose(e.high, 0.8129, abs_tol=1e-4)
    assert np.isnan(share_estimate("fl", []).share)


def test_team_study_rows_and_controllers(tmp_path):
    text = """\
base: team-paper-fig2
duration: 2.0
axes:
  start: {relative: {x: {values: [-1.0, -0.8]}, y: {values: [0.3]}}}
"""
    summary = run_study(
        write_study(tmp_path, text), serial=True, out=tmp_path / "out", quiet=True, plot=False
    )
    rows = read_rows(summary.table)
    assert summary.rows == 2 and [r["controller"] for r in rows] == ["mpc", "mpc"]
    assert all(r["min_separation"] is None and r["status"] == "completed" for r in rows)
    fl = write_study(tmp_path, text + "controllers: [mpc, fl]\n", name="fl.yaml")
    assert cli(["sweep", str(fl), "--serial", "--quiet"]) == 2


def test_a_worker_builds_each_problem_once():
    from formation_mpc.sweeps import ControllerCache, batches, build_cells, load_base
    from formation_mpc.sweeps.engine import run_batch, units_of
    from formation_mpc.sweeps.study import validate_study

    s = validate_study(
        {
            "base": "paper-fig2",
            "duration": 1.0,
            "axes": {
                "robot.d": {"values": [0.1]},
                "start": {"relative": {"x": {"values": [-1, -0.5, 0.5]}, "y": {"values": [0.4]}}},
            },
        },
        name="t",
    )
    units = units_of(build_cells(s, load_base(s, None)), ["mpc"])
    cache = ControllerCache()
    (group,) = batches(units, size=10)
    shared = run_batch(group, cache)
    assert (cache.built, cache.reused) == (1, 2)
    fresh = [run_batch([u], ControllerCache())[0] for u in group]
    assert comparable(shared) == comparable(fresh)  # reuse changes no number


def test_an_existing_scheduler_is_used(reference, tmp_path):
    from distributed import LocalCluster

    _, expected = reference
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as cluster:
        lines = []
        summary = run_study(
            write_study(tmp_path),
            scheduler=cluster.scheduler_address,
            out=tmp_path / "out",
            plot=False,
            quiet=False,
            echo=lines.append,
        )
    assert lines[0] == "small: 8 cells x mpc, fl, all valid"
    assert lines[1].startswith("dashboard: http")
    assert comparable(read_rows(summary.table)) == comparable(expected)


def test_the_local_cluster_starts_its_workers_with_ctrl_c_ignored():
    import signal
    import types

    from formation_mpc.sweeps._worker import ControllerCachePlugin
    from formation_mpc.sweeps.engine import DaskOptions, _client

    # A Ctrl-C reaches the whole process group: the workers are started with SIGINT
    # ignored (it stays so in a child) instead of printing tracebacks, and the command's
    # own handler is back once they are up. A fake cluster records what it started under.
    seen = {}

    class Cluster:
        def __init__(self, **kwargs):
            seen["sigint"] = signal.getsignal(signal.SIGINT)

        def close(self):
            pass

    class Client:
        def __init__(self, cluster):
            pass

        def close(self):
            pass

    fake = types.SimpleNamespace(LocalCluster=Cluster, Client=Client)
    before = signal.getsignal(signal.SIGINT)
    with _client(fake, DaskOptions(workers=1)):
        assert signal.getsignal(signal.SIGINT) is before
    assert seen["sigint"] is signal.SIG_IGN
    # a worker the nanny restarts later ignores it too, through the plugin (local only)
    plugin = ControllerCachePlugin(ignore_sigint=True)
    try:
        plugin.setup(None)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
    ControllerCachePlugin().setup(None)
    assert signal.getsignal(signal.SIGINT) is before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        # It named no option ("missing port number in address 'nonsense'").
        (["--scheduler", "nonsense"], "--scheduler: expected [tcp://]HOST:PORT"),
        # It waited 30 s for a scheduler at an address that cannot be one.
        (["--scheduler", "tcp://999.1.1.1:8786"], "--scheduler: 999.1.1.1 is not an IPv4"),
        (["--scheduler", "foo://h:1"], "--scheduler: unknown protocol 'foo'"),
        # Ignored in silence.
        (["--serial", "--workers", "2"], "--workers: applies to a run on Dask"),
        (["--serial", "--scheduler", "tcp://127.0.0.1:8786"], "--scheduler: applies to a run"),
        # The table went into the current folder.
        (["--out", ""], "--out: an empty name"),
    ],
)
def test_sweep_options_that_cannot_apply_are_refused_before_anything_runs(
    tmp_path, capsys, monkeypatch, args, message
):
    from formation_mpc.cli import main

    monkeypatch.chdir(tmp_path)
    study = Path(__file__).parents[1] / "examples" / "studies" / "fig2-region.yaml"
    assert main(["sweep", str(study), *args]) == 2
    assert capsys.readouterr().err.startswith(f"error: {message}")
    assert list(tmp_path.iterdir()) == []


def test_a_scheduler_address_of_the_right_form_passes():
    from formation_mpc.apps.sweep import scheduler_problem

    for ok in ("tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://sched.lab:8786", "inproc://x"):
        assert scheduler_problem(ok) == "", ok


def test_a_folder_another_study_or_run_writes_into_is_refused(tmp_path, capsys):
    # Two sweeps into one --out both ran the same rows; one into a run's folder mixed files.
    from formation_mpc.cli import main
    from formation_mpc.results.files import results_folder

    study = Path(__file__).parents[1] / "examples" / "studies" / "fig2-region.yaml"
    with results_folder(tmp_path / "held"):
        assert main(["sweep", str(study), "--serial", "--out", str(tmp_path / "held")]) == 1
    err = capsys.readouterr().err
    assert "another run" in err and "is writing into this folder" in err, err
    assert not (tmp_path / "held" / "study.json").exists()


def test_a_run_and_a_study_do_not_share_a_folder(tmp_path, capsys):
    # A run into a finished study's folder (or a study into a run's) mixed their files.
    from formation_mpc.cli import main

    study = Path(__file__).parents[1] / "examples" / "studies" / "fig2-region.yaml"
    done = tmp_path / "study"
    done.mkdir()
    (done / "study.json").write_text("{}")
    assert main(["run", "paper-fig2", "--out", str(done), "--quiet"]) == 1
    assert "holds a study's results (study.json)" in capsys.readouterr().err
    assert sorted(p.name for p in done.iterdir()) == ["study.json"]
    ran = tmp_path / "run"
    ran.mkdir()
    (ran / "trajectory.csv").write_text("t\n")
    assert main(["sweep", str(study), "--serial", "--out", str(ran)]) == 1
    assert "holds a run's results (trajectory.csv)" in capsys.readouterr().err
    assert sorted(p.name for p in ran.iterdir()) == ["trajectory.csv"]
