"""Learns a radiance cache from a radiance function of your own and draws what it learned.

`radiance(x, w)` below is the function to replace: any numpy function of points x (n, 3) and
unit directions w (n, 3) returning RGB radiance (n, 3). The cache records it at random points
and directions (immediate learning: the octree and the directional grids refine as records
arrive; half the records fall in a denser region around (0.5, 0.5, 0), as a renderer's do
where its medium is denser), then the script draws, for a few points, the true radiance, the learned control
variate g~ and the cache's sampling density on the lat-long map (s across, t down: the pictures
smc-inspect draws), and the octree cut by the plane z = 0 coloured by leaf depth. Writes
learn_field.png and prints the relative error of g~ at each drawn point.

    PYTHONPATH=build/release/examples/python python3 examples/python/learn_field.py
"""
import argparse
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import smc  # noqa: E402


def radiance(x, w):
    """A sun whose direction turns with x, over a sky brighter towards +z, dimmer with y."""
    angle = 1.2 * x[:, 0:1]
    sun = np.concatenate([np.sin(angle), np.zeros_like(angle), np.cos(angle)], axis=1)
    c = np.maximum(0.0, np.sum(w * sun, axis=1))
    sky = 0.3 + 0.2 * w[:, 2] - 0.1 * x[:, 1]
    lobe = 6.0 * c**16
    return np.stack([sky + lobe, sky + 0.8 * lobe, 1.4 * sky + 0.5 * lobe], axis=1).astype(
        np.float32)


def progress(done, total, step):
    """A progress line: rewritten in place on a terminal, one plain line per tenth to a file."""
    if sys.stdout.isatty():
        print(f"\rrecorded {done:>9} of {total}", end="\n" if done == total else "", flush=True)
    elif done * 10 // total != (done - step) * 10 // total:
        print(f"recorded {done} of {total}", flush=True)


DENSE = np.array([0.5, 0.5, 0.0], np.float32)


def uniform_directions(u):
    return smc.st_to_direction(u)  # the equal-area map: uniform (s, t) is uniform on the sphere


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", type=int, default=2_000_000)
    ap.add_argument("--batch", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="learn_field.png")
    a = ap.parse_args()

    cache = smc.RadianceCache(threshold=128.0, max_depth=4)
    for k in range(0, a.records, a.batch):
        n = min(a.batch, a.records - k)
        x = smc.uniform((n, 3), a.seed, 2 * k) * np.float32(2.0) - np.float32(1.0)
        x[: n // 2] = DENSE + np.float32(0.25) * x[: n // 2]  # the denser region
        w = uniform_directions(smc.uniform((n, 2), a.seed, 2 * k + 1))
        cache.record(x, w, radiance(x, w))
        progress(k + n, a.records, n)
    st = cache.stats()
    print(f"{st['leaves']} leaves, depth {st['depth']}, {st['cells']} cells, "
          f"{st['bytes'] / 2**20:.1f} MB, {st['splits']} splits")

    points = np.array([[-0.8, -0.5, 0.0], [0.0, 0.0, 0.0], [0.55, 0.45, 0.0]], np.float32)
    W, H = 128, 64
    s, t = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
    w = uniform_directions(np.stack([s, t], -1).astype(np.float32)).reshape(-1, 3)
    fig, ax = plt.subplots(len(points) + 1, 3, figsize=(11, 2.2 * (len(points) + 1) + 0.6))
    for row, p in enumerate(points):
        leaf = cache.leaf(int(cache.leaf_at(p)))
        truth = radiance(np.broadcast_to(p, w.shape), w).reshape(H, W, 3)
        learned = leaf.radiance_image(W, H)
        err = np.sqrt(np.mean((learned - truth) ** 2) / np.mean(truth**2))
        print(f"point {p}: depth {cache.depth(int(cache.leaf_at(p)))}, leaf of {leaf.shape[0]}x{leaf.shape[1]} cells, relative RMS error "
              f"of g~ {err:.3f}")
        top = max(truth.max(), learned.max())
        ax[row, 0].imshow(np.clip(truth / top, 0, 1))
        where = ", ".join(f"{float(v):.2f}" for v in p)
        ax[row, 0].set_title(f"radiance(x, w) at x = ({where})", fontsize=9)
        ax[row, 1].imshow(np.clip(learned / top, 0, 1))
        ax[row, 1].set_title(f"learned g~ ({leaf.shape[0]} x {leaf.shape[1]} cells, "
                             f"error {err:.1%})", fontsize=9)
        im = ax[row, 2].imshow(leaf.pdf_image(W, H), cmap="viridis")
        ax[row, 2].set_title("sampling density p(w) 4 pi", fontsize=9)
        fig.colorbar(im, ax=ax[row, 2], fraction=0.025)
    cut = cache.slice("z", 0.0, 256)
    im = ax[-1, 0].imshow(cut["depth"], cmap="viridis", extent=(-1, 1, -1, 1))
    ax[-1, 0].scatter(points[:, 0], points[:, 1], c="red", s=12)
    ax[-1, 0].set_title("octree at z = 0: leaf depth (x across, y up)", fontsize=9)
    fig.colorbar(im, ax=ax[-1, 0], fraction=0.04)
    for i in range(3):
        for j in range(3 if i < len(points) else 1):
            ax[i, j].set_xticks([])
            ax[i, j].set_yticks([])
    ax[-1, 1].axis("off")
    ax[-1, 2].axis("off")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
