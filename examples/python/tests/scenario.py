"""The staged-learning scenario that tests/test_against_cpp.py runs from Python and
smc-python-reference runs in C++ (examples/python/reference.cpp): the same pcg32 streams, the
same field, the same calls."""
import numpy as np

import smc

VERTICES = 4000  # per stage
STAGES = 5


def field(w):
    """The test's radiance L(w): v = w_z + 1.5, L = (v, 2v, 3v), in float32 operations."""
    v = w[..., 2] + np.float32(1.5)
    return np.stack([v, np.float32(2.0) * v, np.float32(3.0) * v], axis=-1)


def phase_of(name):
    return smc.Phase.henyey_greenstein(0.5) if name == "hg" else smc.Phase.isotropic()


def inputs(mode, seed, s, n=VERTICES):
    """Stage s's points, directions (w_o, or the ray's with k_t, k_s) and random numbers."""
    x = smc.uniform((n, 3), seed, 3 * s) * np.float32(2.0) - np.float32(1.0)
    a = smc.uniform((n, 3 if mode == "step" else 2), seed, 3 * s + 1)
    u = smc.uniform((n, 4 if mode == "step" else 3), seed, 3 * s + 2)
    if mode == "step":
        k_t = np.ascontiguousarray(a[:, 2])
        return x, (smc.st_to_direction(a[:, :2]), k_t, (np.float32(1.0) - k_t) * np.float32(0.8)), u
    return x, (smc.st_to_direction(a),), u


def run(mode, strategy, phase, seed, recorders=1, stages=STAGES, n=VERTICES, cache=None):
    """Learns a cache in `stages` staged batches; returns (cache, each stage's estimates). With
    several recorders the batch is split between them in order, with explicit keys (one path
    per vertex, in the order of the automatic keys one recorder takes)."""
    cache = cache or smc.RadianceCache(threshold=32.0)
    ph = phase_of(phase)
    est = (smc.StepEstimator if mode == "step" else smc.InscatterEstimator)(cache, strategy)
    recs = [smc.StagedRecorder(cache) for _ in range(recorders)]
    stages_out = []
    for s in range(stages):
        x, d, u = inputs(mode, seed, s, n)
        if recorders == 1:
            b = est.begin(x, *d, ph, u)
            out = est.finish(b, field(b.direction), recs[0])
        else:
            keys = np.arange(s * n, (s + 1) * n, dtype=np.uint64)
            out = np.empty((n, 3), np.float32)
            for r, idx in zip(recs, np.array_split(np.arange(n), recorders)):
                b = est.begin(x[idx], *(a[idx] for a in d), ph, u[idx])
                out[idx] = est.finish(b, field(b.direction), r, keys[idx])
        stages_out.append(out)
        smc.merge_stage(cache, recs)
    return cache, stages_out
