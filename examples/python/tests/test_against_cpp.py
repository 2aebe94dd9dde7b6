"""The batched estimators from Python give the C++ numbers bit for bit: the same scenario run
by smc-python-reference (C++) and by the module (tests/scenario.py), the last stage's estimates
and the learned caches compared byte for byte."""
import os
import subprocess

import numpy as np
import pytest

import scenario
import smc

REFERENCE = os.environ.get("SMC_PYTHON_REFERENCE")

CASES = [("inscatter", s, "isotropic") for s in smc.STRATEGIES] + [
    ("inscatter", "is1_cv2", "hg"),
    ("step", "is1_cv2", "isotropic"),
    ("step", "is0_cv0", "hg"),
]


@pytest.mark.skipif(not REFERENCE, reason="SMC_PYTHON_REFERENCE is not set (ctest sets it)")
@pytest.mark.parametrize("mode,strategy,phase", CASES)
def test_same_estimates_and_cache_as_cpp(tmp_path, mode, strategy, phase):
    seed = 7
    prefix = str(tmp_path / "cpp")
    subprocess.run([REFERENCE, mode, strategy, phase, str(seed), prefix], check=True)
    cpp = np.fromfile(prefix + ".est", dtype=np.float32).reshape(-1, 3)
    cache, stages = scenario.run(mode, strategy, phase, seed)
    est = stages[-1]
    assert est.shape == cpp.shape
    assert np.all(np.isfinite(cpp))  # (equal NaNs would compare equal below)
    assert np.array_equal(est.view(np.uint32), cpp.view(np.uint32))  # bit for bit (NaN too)
    cache.save(str(tmp_path / "py.smc"))
    assert (tmp_path / "py.smc").read_bytes() == (tmp_path / "cpp.smc").read_bytes()
    if strategy != "is0_cv0":
        assert cache.stats()["splits"] > 0  # the scenario refines: the merges are compared too
