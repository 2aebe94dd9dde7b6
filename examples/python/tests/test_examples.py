"""The two example scripts run and draw their PNGs (small sizes)."""
import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = os.path.dirname(HERE)
pytest.importorskip("matplotlib")  # the scripts draw with it (Debian: python3-matplotlib)


@pytest.mark.parametrize("script,args", [
    ("strategies.py", ["--stages", "4", "--vertices", "5000"]),
    ("strategies.py", ["--stages", "3", "--vertices", "5000", "--g", "0.6", "--phase-aware"]),
    ("learn_field.py", ["--records", "300000"]),
])
def test_example_runs_and_draws(tmp_path, script, args):
    out = tmp_path / "out.png"
    r = subprocess.run([sys.executable, os.path.join(SCRIPTS, script), *args, "--out", str(out)],
                       capture_output=True, text=True, env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in r.stdout
