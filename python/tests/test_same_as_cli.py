"""A study run from Python writes the same bytes as the same study from the command line
(manifest argv and timings aside)."""

from conftest import run_cli, same_study

import ilcsweep


def test_a_run_writes_the_cli_s_bytes(cli, tmp_path):
    r = run_cli(cli, "run", "--arms", "48", "--trials", "3", "--seed", "7", "--set", "law.rectify=fixed",
                "--backend", "cpu", "--rows", "parquet", "--chunk", "20", "--out", str(tmp_path / "cli"))
    assert r.returncode == 0, r.stderr
    ilcsweep.run({"law.rectify": "fixed"}, arms=48, trials=3, seed=7, backend="cpu", rows="parquet",
                 chunk=20, out=tmp_path / "py", progress=False)
    assert same_study(tmp_path / "cli", tmp_path / "py") == []
    assert (tmp_path / "py" / "trials.parquet").is_file()


def test_a_sweep_writes_the_cli_s_bytes(cli, tmp_path):
    r = run_cli(cli, "sweep", "--grid", "gamma=50,100", "--grid", "h=0.02:0.05:2", "--arms-per-point", "16",
                "--trials", "3", "--seed", "3", "--backend", "cpu", "--objective", "p50-tail",
                "--out", str(tmp_path / "cli"))
    assert r.returncode == 0, r.stderr
    ilcsweep.sweep(grid={"gamma": [50, 100], "h": "0.02:0.05:2"}, arms=16, trials=3, seed=3,
                   backend="cpu", objective="p50-tail", out=tmp_path / "py", progress=False)
    assert same_study(tmp_path / "cli", tmp_path / "py") == []


def test_a_tune_writes_the_cli_s_bytes(cli, tmp_path):
    r = run_cli(cli, "tune", "--space", "gamma=20:400:log", "--candidates", "6", "--max-rounds", "2",
                "--trials", "2", "--seed", "5", "--set", "sim.t_end=1", "--backend", "cpu",
                "--out", str(tmp_path / "cli"))
    assert r.returncode == 0, r.stderr
    ilcsweep.tune({"sim": {"t_end": 1}}, space={"gamma": (20, 400, "log")}, candidates=6, max_rounds=2,
                  trials=2, seed=5, backend="cpu", out=tmp_path / "py", progress=False)
    assert same_study(tmp_path / "cli", tmp_path / "py") == []
