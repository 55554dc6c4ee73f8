"""docs/python.md's walk-through (examples/python/walkthrough.py) runs end to end."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_the_walkthrough_runs_end_to_end(tmp_path):
    env = dict(os.environ, BSTUNE_WALKTHROUGH_EVALS="20")
    p = subprocess.run([sys.executable, os.path.join(ROOT, "examples", "python", "walkthrough.py"),
                        str(tmp_path)], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "identified at" in p.stdout and "tuned gains e1 rms" in p.stdout
    assert (tmp_path / "MODEL.json").exists() and (tmp_path / "GAINS.json").exists()
