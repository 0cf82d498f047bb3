"""Shared fixtures: the command-line binary to compare with, and a study directory helper."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def cli() -> str:
    """The ilcsweep binary of this checkout (ILCSWEEP_BIN, else target/release/ilcsweep,
    built by the README's test command)."""
    b = os.environ.get("ILCSWEEP_BIN") or str(ROOT / "target" / "release" / "ilcsweep")
    if not os.path.isfile(b):
        pytest.fail(f"{b}: no ilcsweep binary (run `cargo build --release` first, or set ILCSWEEP_BIN)")
    return b


def run_cli(cli: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([cli, *args, "-q"], capture_output=True, text=True, check=False)


# Keys of manifest.json that say how and when a study ran, not what it computed.
INVOCATION_KEYS = {"argv", "resume", "timings"}


def same_study(a: pathlib.Path, b: pathlib.Path) -> list:
    """The differences between two study directories: every file byte for byte, manifests
    aside from `INVOCATION_KEYS`, report.md's `Command:` line (the argv), chunk states aside (they record the engine's seconds), and
    the lock (its holder's PID)."""
    diffs = []
    names = lambda d: {
        p.relative_to(d)
        for p in d.rglob("*")
        if p.is_file() and p.name != ".ilcsweep.lock" and not p.name.endswith(".state")
    }
    for rel in sorted(names(a) | names(b)):
        pa, pb = a / rel, b / rel
        if not pa.is_file() or not pb.is_file():
            diffs.append(f"{rel}: only in one")
        elif rel.name.endswith(".json") and rel.name != "best.json":
            ja, jb = json.loads(pa.read_text()), json.loads(pb.read_text())
            for k in set(ja) | set(jb):
                if k not in INVOCATION_KEYS and ja.get(k) != jb.get(k):
                    diffs.append(f"{rel}: `{k}` differs")
        elif rel.name == "report.md":
            # Its `Command:` line is the invocation's argv.
            strip = lambda p: [l for l in p.read_text().splitlines() if not l.startswith("Command: ")]
            if strip(pa) != strip(pb):
                diffs.append(f"{rel}: differs beyond its Command line")
        elif pa.read_bytes() != pb.read_bytes():
            diffs.append(f"{rel}: bytes differ")
    return diffs
