"""Bad input raises ConfigError with the command line's one-line message; a failure while
running raises RunError; nothing is left behind by a refusal."""

import pathlib

import pytest

import ilcsweep


def test_an_unknown_key_is_a_config_error_naming_it(tmp_path):
    with pytest.raises(ilcsweep.ConfigError, match="law.rectfy") as e:
        ilcsweep.run({"law.rectfy": "fixed"}, arms=4, out=tmp_path / "x", progress=False)
    assert "\n" not in str(e.value)
    assert isinstance(e.value, ValueError) and isinstance(e.value, ilcsweep.Error)
    assert not (tmp_path / "x").exists()


def test_a_bad_value_names_key_and_value(tmp_path):
    with pytest.raises(ilcsweep.ConfigError, match="rectify"):
        ilcsweep.run({"law": {"rectify": "nope"}}, arms=4, out=tmp_path / "x", progress=False)
    with pytest.raises(ilcsweep.ConfigError, match="chunk=0"):
        ilcsweep.run(arms=4, chunk=0, out=tmp_path / "y", progress=False)
    with pytest.raises(ilcsweep.ConfigError, match="gamma"):
        ilcsweep.sweep(grid={"gamma": "1:2"}, out=tmp_path / "z", progress=False)
    with pytest.raises(ilcsweep.ConfigError, match="no-such-preset"):
        ilcsweep.run("no-such-preset", out=tmp_path / "w", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_the_cli_message_is_the_same(cli, tmp_path):
    import subprocess

    r = subprocess.run([cli, "run", "--set", "law.rectfy=fixed", "--out", str(tmp_path / "c")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    with pytest.raises(ilcsweep.ConfigError) as e:
        ilcsweep.run({"law.rectfy": "fixed"}, out=tmp_path / "p", progress=False)
    assert r.stderr.strip() == f"error: {e.value}"


def test_a_study_over_another_is_refused_and_force_replaces_it(tmp_path):
    ilcsweep.run(arms=4, trials=1, backend="cpu", out=tmp_path / "s", progress=False)
    before = (tmp_path / "s" / "summary.csv").read_bytes()
    with pytest.raises(ilcsweep.ConfigError, match="force"):
        ilcsweep.run(arms=4, trials=2, backend="cpu", out=tmp_path / "s", progress=False)
    assert (tmp_path / "s" / "summary.csv").read_bytes() == before
    s = ilcsweep.run(arms=4, trials=2, backend="cpu", out=tmp_path / "s", force=True, progress=False)
    assert list(s.summary["trial"]) == [1, 2]


def test_a_failure_while_running_is_a_run_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(ilcsweep.RunError) as e:
        ilcsweep.run(arms=4, trials=1, backend="cpu", out=blocker / "out", progress=False)
    assert isinstance(e.value, RuntimeError)


def test_opening_what_is_not_a_study_is_a_config_error(tmp_path):
    with pytest.raises(ilcsweep.ConfigError, match="manifest.json"):
        ilcsweep.open(tmp_path)
    with pytest.raises(ilcsweep.ConfigError, match="manifest.json"):
        ilcsweep.resume(tmp_path, progress=False)


def test_rows_none_has_no_trials(tmp_path):
    s = ilcsweep.run(arms=4, trials=1, backend="cpu", rows="none", out=tmp_path / "n", progress=False)
    with pytest.raises(ilcsweep.RunError, match="no per-arm rows"):
        s.trials
