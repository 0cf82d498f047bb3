"""The API: studies, their DataFrames, the one-arm and utility calls."""

import math
import os
import pathlib
import threading
import time

import pandas as pd
import pytest

import ilcsweep

SMALL = {"sim.t_end": 1.0}


def test_a_run_returns_a_study_with_its_tables(tmp_path):
    s = ilcsweep.run(SMALL, arms=40, trials=3, seed=2, backend="cpu", out=tmp_path / "r", progress=False)
    assert isinstance(s, ilcsweep.Study) and s.complete and s.command == "run"
    assert s.path == tmp_path / "r"
    assert list(s.summary["trial"]) == [1, 2, 3]
    assert (s.summary["arms"] == 40).all()
    # Every arm and trial: 40 × 3 rows, the initial states and metrics; a failed arm's t* is inf.
    assert s.trials.shape[0] == 120 and {"arm", "trial", "t_track", "tail1"} <= set(s.trials.columns)
    assert s.trials_arrow().num_rows == 120
    assert s.trials_polars().height == 120
    assert s.manifest["config"]["sim"]["arms"] == 40
    assert "convergence.svg" in s.plots
    assert ilcsweep.open(s.path).summary.equals(s.summary)


def test_parquet_and_csv_rows_read_the_same(tmp_path):
    a = ilcsweep.run(SMALL, arms=30, trials=2, seed=9, backend="cpu", rows="csv", out=tmp_path / "c", progress=False)
    b = ilcsweep.run(SMALL, arms=30, trials=2, seed=9, backend="cpu", rows="parquet", out=tmp_path / "p", progress=False)
    assert (tmp_path / "c" / "trials.csv").is_file() and (tmp_path / "p" / "trials.parquet").is_file()
    ta, tb = a.trials, b.trials
    assert list(ta.columns) == list(tb.columns)
    for col in ta.columns:
        assert ta[col].astype(float).equals(tb[col].astype(float)), col


def test_a_sweep_ranks_with_intervals_and_marks(tmp_path):
    s = ilcsweep.sweep(SMALL, grid={"gamma": [50, 100, 200], "a": "1:4:2"}, arms=12, trials=3, seed=1,
                       backend="cpu", objective="p50-tail", out=tmp_path / "s", progress=False)
    assert s.points.shape[0] == 6
    r = s.ranking
    assert list(r["rank"]) == list(range(1, 7))
    assert {"gamma", "a", "objective", "ci_lo", "ci_hi", "indistinguishable_from_best"} <= set(r.columns)
    assert r["indistinguishable_from_best"].iloc[0]
    assert s.best["point"] == r["point"].iloc[0]
    assert set(s.summary["point"]) == set(range(6))


def test_a_robust_sweep_ranks_the_other_axes_by_their_worst(tmp_path):
    s = ilcsweep.sweep({"sim.t_end": 0.3}, grid={"gamma": [50, 100, 200], "mismatch": [0, 0.1, 0.2]}, arms=8,
                       trials=3, seed=1, backend="cpu", objective="p50-tail", objective_over="worst:mismatch",
                       out=tmp_path / "w", progress=False)
    assert s.manifest["objective_over"] == "worst:mismatch"
    r = s.robust
    assert list(r["rank"]) == [1, 2, 3] and set(r["combine"]) == {"worst"} and set(r["axis"]) == {"mismatch"}
    assert r["objective"].is_monotonic_increasing
    # Each robust point's value is the worst of its gamma's points' objectives.
    last = s.summary[s.summary["trial"] == 3]
    per = last.assign(v=last[["tail1_p50", "tail2_p50"]].max(axis=1)).groupby("gamma")["v"].max()
    for _, row in r.iterrows():
        assert row["objective"] == per[row["gamma"]]
    with pytest.raises(ilcsweep.ConfigError, match="not an axis of the grid"):
        ilcsweep.sweep({"sim.t_end": 0.3}, grid={"gamma": [50, 100]}, arms=4, trials=2, backend="cpu",
                       objective_over="worst:mismatch", out=tmp_path / "bad", progress=False)
    assert not (tmp_path / "bad").exists()


def test_a_tune_races_and_names_its_best(tmp_path):
    s = ilcsweep.tune(SMALL, space={"gamma": (20, 400, "log"), "h": "0.02:0.08"}, candidates=6,
                      budget=2_000_000, trials=2, seed=3, backend="cpu", out=tmp_path / "t", progress=False)
    assert s.command == "tune"
    assert s.ranking.shape[0] == 6
    assert "params" in s.best or "candidate" in s.best
    assert (tmp_path / "t" / "rounds.csv").is_file()


def test_out_left_out_is_a_kept_temporary_directory():
    s = ilcsweep.run(SMALL, arms=4, trials=2, backend="cpu", progress=False)
    assert s.path.is_dir() and s.path.name.startswith("ilcsweep-run-")
    assert (s.path / "summary.csv").is_file()


def test_shards_merge_into_the_whole_run(tmp_path):
    kw = dict(arms=40, trials=2, seed=6, backend="cpu", chunk=10, progress=False)
    whole = ilcsweep.run(SMALL, out=tmp_path / "whole", **kw)
    for i in (1, 2):
        part = ilcsweep.run(SMALL, out=tmp_path / f"s{i}", shard=f"{i}/2", **kw)
        assert not part.complete or part.text
    merged = ilcsweep.merge([tmp_path / "s1", tmp_path / "s2"], out=tmp_path / "m", progress=False)
    assert (merged.path / "trials.csv").read_bytes() == (whole.path / "trials.csv").read_bytes()
    assert (merged.path / "summary.csv").read_bytes() == (whole.path / "summary.csv").read_bytes()


def test_validate_gives_the_checks_as_values():
    v = ilcsweep.validate({"gamma": 400})
    assert v["rho"]["u_model"] == pytest.approx(399.0)
    assert v["steps"] == 10000 and len(v["pulse_areas"]) == v["trials"]
    assert v["config"]["law"]["gamma_p"][0] == 400
    assert v["stability"]["min_substeps"] >= 1


def test_devices_lists_adapters():
    d = ilcsweep.devices()
    assert isinstance(d["adapters"], list)
    for a in d["adapters"]:
        assert {"index", "name", "backend", "max_storage_binding_mib"} <= set(a)


def test_trace_from_states_and_a_replay(tmp_path):
    df = ilcsweep.trace(SMALL, x0=[0.5, 0.8, 0.2, 0.2], trials=2, out=tmp_path / "x")
    assert isinstance(df, pd.DataFrame) and list(df["trial"].unique()) == [1, 2]
    assert {"t", "q1", "q2", "e1", "u1"} <= set(df.columns)
    s = ilcsweep.run(SMALL, arms=8, trials=2, seed=4, backend="cpu", out=tmp_path / "r", progress=False)
    rep = ilcsweep.trace(s, arm=3, out=tmp_path / "rep")
    first = rep[rep["trial"] == 1].iloc[0]
    row = s.trials[(s.trials["arm"] == 3) & (s.trials["trial"] == 1)].iloc[0]
    assert first["q1"] == row["q1_0"] and first["qd2"] == row["qd2_0"]


def test_the_gil_is_released_while_a_study_runs(tmp_path):
    ticks = 0
    done = threading.Event()

    def count():
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    t0 = time.time()
    ilcsweep.run(arms=2000, trials=2, backend="cpu", out=tmp_path / "g", progress=False)
    elapsed = time.time() - t0
    done.set()
    t.join()
    # A thread that holds the GIL for the whole study would leave the counter near 0.
    assert elapsed > 0.2, "the study is too short to tell"
    assert ticks > 0.3 * elapsed / 0.001 * 0.1


def test_nothing_is_printed_unless_asked(tmp_path, capfd):
    ilcsweep.run(SMALL, arms=8, trials=2, backend="cpu", out=tmp_path / "q", progress=False)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_the_runtime_s_warnings_are_python_warnings(tmp_path):
    # Too few arms per point for a finite interval of a 95th percentile: the runtime warns.
    with pytest.warns(ilcsweep.StudyWarning, match="too few for a finite 95% interval"):
        ilcsweep.sweep(SMALL, grid={"gamma": [50, 100]}, arms=12, trials=2, backend="cpu",
                       out=tmp_path / "w", progress=False)


def test_progress_is_a_tqdm_bar_on_stderr_when_asked(tmp_path, capfd):
    pytest.importorskip("tqdm")
    ilcsweep.run(arms=3000, trials=2, backend="cpu", out=tmp_path / "p", progress=True)
    out, err = capfd.readouterr()
    assert out == ""
    assert "arm-step" in err and "run" in err
