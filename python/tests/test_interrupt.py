"""Ctrl-C: a SIGINT to a process running a study raises KeyboardInterrupt within 2 s and leaves
the study resumable; resumed, it writes the bytes of an uninterrupted run."""

import json
import signal
import subprocess
import sys
import time

import ilcsweep

CHILD = """
import sys, ilcsweep
try:
    ilcsweep.run({"sim.t_end": 1.0}, arms=40000, trials=3, seed=11, backend="cpu", chunk=1000,
                 out=sys.argv[1], progress=False)
    print("finished")
except KeyboardInterrupt as e:
    print("KeyboardInterrupt:", e)
    sys.exit(130)
"""


def test_sigint_raises_keyboard_interrupt_and_the_study_resumes(tmp_path):
    out = tmp_path / "study"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(out)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not list((out / "chunks").glob("*.state")) if (out / "chunks").is_dir() else True:
        assert child.poll() is None, child.communicate()
        assert time.time() < deadline, "no chunk committed in 120 s"
        time.sleep(0.02)
    t0 = time.time()
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=30)
    waited = time.time() - t0
    assert child.returncode == 130, (stdout, stderr)
    assert stdout.startswith("KeyboardInterrupt:") and "resume" in stdout, stdout
    assert waited < 2.0, f"KeyboardInterrupt came {waited:.2f} s after SIGINT"
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "interrupted"

    s = ilcsweep.resume(out, progress=False)
    assert s.complete
    whole = ilcsweep.run({"sim.t_end": 1.0}, arms=40000, trials=3, seed=11, backend="cpu", chunk=1000,
                         out=tmp_path / "whole", progress=False)
    for name in ("trials.csv", "summary.csv", "summary.json"):
        assert (out / name).read_bytes() == (whole.path / name).read_bytes(), name
