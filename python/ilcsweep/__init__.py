"""ilcsweep: Monte Carlo studies of U-model iterative learning control of a 2-DOF arm.

The study runtime of the ``ilcsweep`` command line, from Python. Each study call (``run``,
``sweep``, ``tune``, ``merge``, ``resume``) takes the configuration the command line takes
(a preset name, a TOML file, or a dict of dotted keys or nested tables), runs the study in
the library with the GIL released, and returns a :class:`Study` whose tables are pandas
DataFrames read from the files it wrote: the same bytes the command line writes.

Ctrl-C stops a study within a second or two: the chunks it finished stay committed, the
manifest says ``interrupted``, and :func:`resume` finishes it. Bad input raises
:class:`ConfigError` with the command line's one-line message; a failure while running raises
:class:`RunError`. Nothing is printed: the runtime's warnings become :class:`StudyWarning`
warnings, its notes go to the ``ilcsweep`` logger, and a tqdm bar is drawn only if tqdm is
installed (``progress=False`` turns it off).
"""

from __future__ import annotations

import json
import logging
import math
import os
import pathlib
import tempfile
import warnings
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

from . import _ilcsweep as _native
from ._study import Study

__all__ = [
    "run",
    "sweep",
    "tune",
    "merge",
    "resume",
    "open",
    "trace",
    "validate",
    "devices",
    "Study",
    "Error",
    "ConfigError",
    "RunError",
    "StudyWarning",
]

__version__ = _native.version()

PathLike = Union[str, "os.PathLike[str]"]
Config = Union[None, str, "os.PathLike[str]", Mapping[str, Any]]

_log = logging.getLogger("ilcsweep")


class Error(Exception):
    """Any error of ilcsweep."""


class ConfigError(Error, ValueError):
    """Bad input: a key, flag or value the study refuses (the command line's exit code 2)."""


class RunError(Error, RuntimeError):
    """A failure while the study ran (the command line's exit code 1)."""


class StudyWarning(UserWarning):
    """A warning of the runtime (a damaged chunk run again, a plan's warning)."""


# -- configuration -----------------------------------------------------------------------
def _toml(v: Any) -> str:
    """A Python value as a TOML literal (a `--set` value)."""
    if hasattr(v, "item") and not isinstance(v, (list, tuple, dict, str)):
        try:
            v = v.item()  # a NumPy scalar
        except (TypeError, ValueError):
            v = v.tolist()
    if hasattr(v, "tolist") and not isinstance(v, (list, tuple, str)):
        v = v.tolist()  # a NumPy array
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml(x)}" for k, x in v.items()) + "}"
    raise ConfigError(f"{v!r}: not a value a configuration key takes (a number, bool, string or list)")


def _flatten(d: Mapping[str, Any], prefix: str = "") -> List[str]:
    """A dict of dotted keys or nested tables as `KEY=VALUE` sets, in order."""
    sets: List[str] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            sets.extend(_flatten(v, key + "."))
        else:
            sets.append(f"{key}={_toml(v)}")
    return sets


def _config(config: Config, preset: Optional[str]) -> Dict[str, Any]:
    """The request's `config` (a TOML file), `preset` and `sets`."""
    req: Dict[str, Any] = {"preset": preset or "paper", "sets": []}
    if config is None:
        return req
    if isinstance(config, Mapping):
        req["sets"] = _flatten(config)
        return req
    if isinstance(config, (str, os.PathLike)):
        text = os.fspath(config)
        if text.endswith(".toml") or os.path.isfile(text):
            req["config"] = text
        else:
            if preset is not None:
                raise ConfigError(f"config={text!r} and preset={preset!r}: give the preset once")
            req["preset"] = text
        return req
    raise ConfigError(f"config={config!r}: expected a preset name, a TOML path or a dict of keys")


def _axes(name: str, axes: Optional[Mapping[str, Any]], joiner: str) -> List[str]:
    """`grid` or `space` as `KEY=VALUES`: a list of values, a "start:stop:count" string, or
    (for a space) a tuple (lo, hi[, "log"])."""
    out: List[str] = []
    for k, v in (axes or {}).items():
        if isinstance(v, str):
            out.append(f"{k}={v}")
            continue
        if hasattr(v, "tolist"):
            v = v.tolist()
        if not isinstance(v, Iterable):
            raise ConfigError(f"{name}[{k!r}]={v!r}: expected a list of values or a string")
        out.append(f"{k}=" + joiner.join(x if isinstance(x, str) else _toml(x) for x in v))
    return out


def _out(out: Optional[PathLike], command: str) -> str:
    if out is not None:
        return os.fspath(out)
    return tempfile.mkdtemp(prefix=f"ilcsweep-{command}-")


def _argv(command: str, given: Dict[str, Any]) -> List[str]:
    """The call as manifest.json's `argv` records it."""
    args = ", ".join(f"{k}={v!r}" for k, v in given.items() if v is not None and v is not False)
    return ["python", f"ilcsweep.{command}({args})"]


def _engine(backend, chunk_arms, adapter, gpu_memory) -> Dict[str, Any]:
    return {
        "backend": backend or "auto",
        "chunk_arms": chunk_arms,
        "adapter": adapter,
        "gpu_memory_mib": gpu_memory,
    }


# -- the study's thread --------------------------------------------------------------------
def _emit(job) -> None:
    for n in job.notes():
        if n.startswith("warning: "):
            warnings.warn(n[len("warning: "):], StudyWarning, stacklevel=4)
        else:
            _log.info(n)


class _Bar:
    """A tqdm bar over the arm-steps of the work in flight (reset at each tune round)."""

    def __init__(self, show: bool):
        self.bar = None
        self.tqdm = None
        if show:
            try:
                from tqdm.auto import tqdm

                self.tqdm = tqdm
            except ImportError:
                pass

    def update(self, progress) -> None:
        if self.tqdm is None:
            return
        done, total, label = progress
        if total == 0:
            return
        if self.bar is None or self.bar.total != total:
            if self.bar is not None:
                self.bar.close()
            self.bar = self.tqdm(total=total, unit="arm-step", unit_scale=True, desc=label, leave=False)
        if done != self.bar.n:
            self.bar.n = done
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _raise(err: Dict[str, str]) -> None:
    kind, msg = err["kind"], err["message"]
    if kind == "usage":
        raise ConfigError(msg)
    if kind == "interrupted":
        raise KeyboardInterrupt(msg)
    raise RunError(msg)


def _drive(request: Dict[str, Any], progress: bool) -> Dict[str, Any]:
    """Runs `request` on the runtime's thread; polls it every 0.1 s with the GIL released, so
    that Ctrl-C (KeyboardInterrupt) stops it within a second or two, committed and resumable."""
    job = _native.start(json.dumps(request))
    bar = _Bar(progress)
    try:
        while not job.wait(0.1):
            bar.update(job.progress())
            _emit(job)
    except KeyboardInterrupt:
        job.stop()
        # The study commits what it finished; a second Ctrl-C leaves it stopping on its own.
        while not job.wait(0.1):
            pass
        _emit(job)
        out = json.loads(job.outcome())
        msg = out.get("error", {}).get("message", "interrupted")
        raise KeyboardInterrupt(msg) from None
    finally:
        bar.close()
    _emit(job)
    out = json.loads(job.outcome())
    if "error" in out:
        _raise(out["error"])
    return out["ok"]


def _study(request: Dict[str, Any], progress: bool) -> Study:
    ok = _drive(request, progress)
    return Study(ok.get("path", request.get("out")), ok)


def _call(request: Dict[str, Any]) -> Any:
    out = json.loads(_native.call(json.dumps(request)))
    if "error" in out:
        _raise(out["error"])
    return out["ok"]


# -- studies -------------------------------------------------------------------------------
def run(
    config: Config = None,
    *,
    preset: Optional[str] = None,
    out: Optional[PathLike] = None,
    arms: Optional[int] = None,
    trials: Optional[int] = None,
    seed: Optional[int] = None,
    rows: Optional[str] = None,
    backend: Optional[str] = None,
    rows_plant: bool = False,
    chunk: Optional[int] = None,
    verify: Optional[int] = None,
    chunk_arms: Optional[int] = None,
    adapter: Optional[int] = None,
    gpu_memory: Optional[int] = None,
    shard: Optional[str] = None,
    force: bool = False,
    progress: bool = True,
) -> Study:
    """A Monte Carlo run: every arm with its own random initial states (``ilcsweep run``).

    config: a preset name ("paper", ...), a TOML file, or a dict of keys
        (``{"law.rectify": "fixed"}`` or ``{"law": {"rectify": "fixed"}}``), laid over
        ``preset`` (default "paper"); docs/config.md lists the keys.
    out: the study directory (default: a new temporary directory, kept; ``Study.path``).
    arms, trials, seed: sim.arms, sim.trials, sim.seed.
    rows: "csv", "parquet" or "none" (output.rows).
    backend: "auto", "gpu", "cpu", "lanes" or "cpu-f32", as ``--backend``.
    The rest are the command line's flags of the same names (``ilcsweep run --help``).
    """
    out_s = _out(out, "run")
    req = _config(config, preset)
    for key, v in (("sim.trials", trials), ("sim.seed", seed), ("sim.arms", arms), ("output.rows", rows)):
        if v is not None:
            req["sets"].append(f"{key}={_toml(v)}")
    req.update(
        command="run",
        out=out_s,
        force=force,
        shard=shard,
        rows_plant=rows_plant,
        chunk=chunk,
        verify=verify,
        engine=_engine(backend, chunk_arms, adapter, gpu_memory),
        argv=_argv("run", dict(config=config, preset=preset, out=out, arms=arms, trials=trials, seed=seed, rows=rows, backend=backend)),
    )
    return _study(req, progress)


def sweep(
    config: Config = None,
    *,
    grid: Optional[Mapping[str, Any]] = None,
    preset: Optional[str] = None,
    out: Optional[PathLike] = None,
    arms: Optional[int] = None,
    trials: Optional[int] = None,
    seed: Optional[int] = None,
    rows: Optional[str] = None,
    backend: Optional[str] = None,
    objective: Optional[str] = None,
    objective_trial: Optional[int] = None,
    objective_over: Optional[str] = None,
    max_diverged: Optional[float] = None,
    heatmap: Optional[str] = None,
    heatmap_axes: Optional[str] = None,
    rows_plant: bool = False,
    chunk: Optional[int] = None,
    verify: Optional[int] = None,
    chunk_arms: Optional[int] = None,
    adapter: Optional[int] = None,
    gpu_memory: Optional[int] = None,
    shard: Optional[str] = None,
    force: bool = False,
    progress: bool = True,
) -> Study:
    """A grid sweep: every grid point a Monte Carlo run over the same sampled arms
    (``ilcsweep sweep``; docs/sweep.md).

    grid: ``{"gamma": [50, 100, 200], "a": "1:4:7"}``: a list of values or "start:stop:count"
        per axis, keyed by an alias (gamma, gamma_p, gamma_d, a, h, ...) or any numeric key.
    arms: Monte Carlo arms per grid point (sweep.arms_per_point).
    objective, objective_trial, objective_over, max_diverged: what best.json minimises, as
        ``--objective`` and its companions.
    The rest as :func:`run`.
    """
    out_s = _out(out, "sweep")
    req = _config(config, preset)
    for key, v in (("sim.trials", trials), ("sim.seed", seed), ("output.rows", rows)):
        if v is not None:
            req["sets"].append(f"{key}={_toml(v)}")
    req.update(
        command="sweep",
        out=out_s,
        grid=_axes("grid", grid, ","),
        arms_per_point=arms,
        objective=objective,
        objective_trial=objective_trial,
        objective_over=objective_over,
        max_diverged=max_diverged,
        heatmap=heatmap,
        heatmap_axes=heatmap_axes,
        force=force,
        shard=shard,
        rows_plant=rows_plant,
        chunk=chunk,
        verify=verify,
        engine=_engine(backend, chunk_arms, adapter, gpu_memory),
        argv=_argv("sweep", dict(config=config, grid=grid, preset=preset, out=out, arms=arms, trials=trials, seed=seed, rows=rows, backend=backend, objective=objective)),
    )
    return _study(req, progress)


def tune(
    config: Config = None,
    *,
    space: Optional[Mapping[str, Any]] = None,
    grid: Optional[Mapping[str, Any]] = None,
    budget: Optional[int] = None,
    preset: Optional[str] = None,
    out: Optional[PathLike] = None,
    arms: Optional[int] = None,
    trials: Optional[int] = None,
    seed: Optional[int] = None,
    backend: Optional[str] = None,
    candidates: Optional[int] = None,
    design_seed: Optional[int] = None,
    max_rounds: Optional[int] = None,
    objective: Optional[str] = None,
    objective_trial: Optional[int] = None,
    objective_over: Optional[str] = None,
    max_diverged: Optional[float] = None,
    chunk: Optional[int] = None,
    verify: Optional[int] = None,
    chunk_arms: Optional[int] = None,
    adapter: Optional[int] = None,
    gpu_memory: Optional[int] = None,
    shard: Optional[str] = None,
    force: bool = False,
    progress: bool = True,
) -> Study:
    """Tunes gains by racing: successive halving with common random numbers over a space or
    a grid, with intervals on the result (``ilcsweep tune``; docs/tune.md).

    space: ``{"gamma": (20, 400, "log"), "h": "0.01:0.1"}``: per dimension (lo, hi[, "log"])
        or "LO:HI[:log]".
    grid: candidates from a grid instead, as :func:`sweep` takes it.
    budget: the most arm-steps (arms × trials × steps) the rounds may use in all.
    arms: arms every candidate runs in the first round (``--first-arms``); each later round
        adds twice the last's.
    A tune keeps no per-arm rows. The rest as :func:`sweep`.
    """
    out_s = _out(out, "tune")
    req = _config(config, preset)
    for key, v in (("sim.trials", trials), ("sim.seed", seed)):
        if v is not None:
            req["sets"].append(f"{key}={_toml(v)}")
    req.update(
        command="tune",
        out=out_s,
        space=_axes("space", space, ":"),
        grid=_axes("grid", grid, ","),
        budget=budget,
        first_arms=arms,
        candidates=candidates,
        design_seed=design_seed,
        max_rounds=max_rounds,
        objective=objective,
        objective_trial=objective_trial,
        objective_over=objective_over,
        max_diverged=max_diverged,
        force=force,
        shard=shard,
        chunk=chunk,
        verify=verify,
        engine=_engine(backend, chunk_arms, adapter, gpu_memory),
        argv=_argv("tune", dict(config=config, space=space, grid=grid, budget=budget, preset=preset, out=out, arms=arms, trials=trials, seed=seed, backend=backend)),
    )
    return _study(req, progress)


def merge(
    dirs: Sequence[PathLike],
    *,
    out: PathLike,
    partial: bool = False,
    force: bool = False,
    progress: bool = True,
) -> Study:
    """Joins the shards of one study (``shard="I/N"``) into the outputs of the unsharded run,
    byte for byte (``ilcsweep merge``; docs/cluster.md)."""
    req = {
        "command": "merge",
        "dirs": [os.fspath(d) for d in dirs],
        "out": os.fspath(out),
        "partial": partial,
        "force": force,
        "argv": _argv("merge", dict(dirs=list(map(os.fspath, dirs)), out=os.fspath(out), partial=partial)),
    }
    return _study(req, progress)


def resume(path: PathLike, *, progress: bool = True) -> Study:
    """Finishes the unfinished study in `path` with the spec recorded there: the outputs are
    byte-identical to an uninterrupted run's (``--resume DIR``)."""
    p = os.fspath(path)
    return _study({"command": "resume", "out": p, "argv": _argv("resume", {"path": p})}, progress)


def open(path: PathLike) -> Study:  # noqa: A001 (named after the command, as documented)
    """Opens a study directory (a finished run, sweep or tune, or one that stopped)."""
    return Study(path)


# -- one arm and utilities -------------------------------------------------------------------
def validate(config: Config = None, *, preset: Optional[str] = None) -> Dict[str, Any]:
    """The configuration resolved and checked, as ``ilcsweep validate`` prints it: `config`
    (the resolved keys), `steps`, `stability` (the stiffest mode, λ·h, the smallest stable
    substeps), `rho` (eq. 16's printed form and the U-model's), `pulse_areas` (per trial),
    `warnings`."""
    req = _config(config, preset)
    req["command"] = "validate"
    return _call(req)


def devices() -> List[Dict[str, Any]]:
    """The GPU adapters wgpu sees, numbered as ``--adapter N`` takes them."""
    return _call({"command": "devices"})


def trace(
    source: Union[Config, Study] = None,
    *,
    x0: Optional[Sequence[Any]] = None,
    arm: Optional[int] = None,
    point: Optional[int] = None,
    trials: Optional[int] = None,
    seed: Optional[int] = None,
    preset: Optional[str] = None,
    out: Optional[PathLike] = None,
):
    """One arm, every control step, on the f64 CPU reference (``ilcsweep trace``), as a pandas
    DataFrame (trace.csv: trial, t, q, qd, the reference, errors, commands, the rectifying
    pulse).

    ``trace(config, x0=[q1, q2, qd1, qd2], trials=K)`` traces given initial states (one
    state, or one per trial); ``trace(study, arm=I[, point=P])`` replays arm I of a finished
    run or sweep exactly.
    """
    import pandas as pd

    out_s = _out(out, "trace")
    if isinstance(source, Study) or (isinstance(source, (str, os.PathLike)) and os.path.isdir(os.fspath(source))):
        req: Dict[str, Any] = {"command": "trace", "from": os.fspath(source), "arm": arm, "point": point}
    else:
        req = _config(source, preset)
        for key, v in (("sim.trials", trials), ("sim.seed", seed)):
            if v is not None:
                req["sets"].append(f"{key}={_toml(v)}")
        states = [] if x0 is None else list(x0)
        if states and not isinstance(states[0], (list, tuple)) and not hasattr(states[0], "tolist"):
            states = [states]
        req.update(command="trace", x0=[[float(v) for v in s] for s in states], arm=arm, point=point)
    req["out"] = out_s
    ok = _call(req)
    return pd.read_csv(pathlib.Path(ok["path"]) / "trace.csv")
