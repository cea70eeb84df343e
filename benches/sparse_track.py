#!/usr/bin/env python3
"""The sparse track: the development shapes with 10,000 points, the defaults against
oracle-tuned PCA-plane projection and CGAL jet smoothing.

    cargo build --release --features cli
    pip install cgal            # optional: the jet rows (CGAL's Python bindings)
    python3 benches/sparse_track.py [--bench ../shared/bench] [--cli target/release/cloud-dictionary]

For each development shape (boot, cat, scorpion) the script draws 10,000 of its 50,000
Poisson-disk samples (seeded) as the clean cloud and adds seeded Gaussian noise of 1, 2
and 3% of the unit radius. It denoises each input with the command line's defaults and
scores it with the development set's `metrics.py` against the shape's mesh and the 10,000
clean points (P2F, P2M both ways, Chamfer; x1e4). The reference rows are tuned **on the
ground truth**, per input (the setting with the lowest P2M over a grid): a PCA-plane
projection onto the least-squares plane of each point's k nearest neighbours (k = 8 to 64,
1 or 2 passes; written here in numpy) and CGAL's `jet_smooth_point_set` (same grid; only
when `import CGAL` works). Prints a Markdown table and counts where the defaults are at or
below both references. Nothing is tuned on these scores.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from tangential import load_metrics  # noqa: E402

SHAPES = ("boot", "cat", "scorpion")
LEVELS = (0.01, 0.02, 0.03)
NEIGHBOURS = (8, 12, 16, 24, 32, 48, 64)
PASSES = (1, 2)
METRICS = ("p2f", "p2m_bidir", "cd")


def pca_plane(points, k, passes):
    """Each point projected onto the least-squares plane of its k nearest neighbours
    (itself included), `passes` times."""
    out = points.copy()
    for _ in range(passes):
        _, idx = cKDTree(out).query(out, k)
        near = out[idx]
        centroid = near.mean(axis=1)
        d = near - centroid[:, None, :]
        covariance = np.einsum("nki,nkj->nij", d, d)
        _, vectors = np.linalg.eigh(covariance)
        normal = vectors[:, :, 0]
        out = out - ((out - centroid) * normal).sum(axis=1)[:, None] * normal
    return out


def cgal_jet():
    """CGAL's jet smoothing as a function of (points, k, passes), or None without CGAL."""
    try:
        from CGAL import CGAL_Point_set_processing_3 as processing
        from CGAL.CGAL_Kernel import Point_3
        from CGAL.CGAL_Point_set_3 import Point_set_3
    except ImportError:
        return None

    def jet(points, k, passes):
        cloud = Point_set_3()
        for p in points:
            cloud.insert(Point_3(*map(float, p)))
        for _ in range(passes):
            processing.jet_smooth_point_set(cloud, k)
        return np.array([[q.x(), q.y(), q.z()] for q in (cloud.point(i) for i in range(cloud.size()))])

    return jet


def oracle(method, noisy, metrics, truth):
    """The grid setting with the lowest P2M: (setting, scores)."""
    best = None
    for k in NEIGHBOURS:
        for passes in PASSES:
            scores = metrics.evaluate(method(noisy, k, passes), truth)
            if best is None or scores["p2m_bidir"] < best[1]["p2m_bidir"]:
                best = (f"k={k}, {passes} pass{'es' if passes > 1 else ''}", scores)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bench", default="../shared/bench")
    parser.add_argument("--cli", default="target/release/cloud-dictionary")
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=14)
    args = parser.parse_args()
    dev = load_metrics(os.path.join(args.bench, "dev", "metrics.py"))
    jet = cgal_jet()
    if jet is None:
        print("CGAL's Python bindings are not installed (pip install cgal): no jet rows", file=sys.stderr)
    print("| input | noise estimate / true | defaults: P2F / P2M / Chamfer | PCA plane (oracle) | jet (oracle) |")
    print("|---|---:|---|---|---|")
    wins = {m: 0 for m in METRICS}
    inputs = 0
    with tempfile.TemporaryDirectory() as tmp:
        for s, shape in enumerate(SHAPES):
            samples = dev.load_points(os.path.join(dev.track_dir(shape, "poisson50k"), "clean.xyz"))
            rng = np.random.default_rng(args.seed + s)
            clean = samples[np.sort(rng.choice(len(samples), args.points, replace=False))]
            truth = dev.GroundTruth(os.path.join(dev.shape_dir(shape), "mesh.ply"), clean=clean)
            for level, sigma in enumerate(LEVELS):
                noise = np.random.default_rng([args.seed, s, level]).normal(scale=sigma, size=clean.shape)
                noisy = clean + noise
                source = os.path.join(tmp, f"{shape}_{sigma:.2f}.xyz")
                np.savetxt(source, noisy, fmt="%.17g")
                out, report_path = source + ".out.xyz", source + ".json"
                subprocess.run([args.cli, "denoise", source, "-o", out, "--report", report_path, "-q"], check=True)
                with open(report_path) as f:
                    estimate = json.load(f)["noise"]
                ours = dev.evaluate(dev.load_points(out), truth)
                references = [oracle(pca_plane, noisy, dev, truth)]
                if jet is not None:
                    references.append(oracle(jet, noisy, dev, truth))
                inputs += 1
                cells = []
                for m in METRICS:
                    won = all(ours[m] <= r[1][m] for r in references)
                    wins[m] += won
                    cells.append(f"{'**' if won else ''}{ours[m] * 1e4:.3f}{'**' if won else ''}")
                row = [f"{shape} {args.points} {sigma:.2f}", f"{estimate / sigma:.3f}", " / ".join(cells)]
                for setting, scores in references:
                    row.append(" / ".join(f"{scores[m] * 1e4:.3f}" for m in METRICS) + f" ({setting})")
                if jet is None:
                    row.append("not run")
                print("| " + " | ".join(row) + " |", flush=True)
    print(f"\nDefaults at or below every reference (bold) on {inputs} inputs:")
    for m in METRICS:
        print(f"- {m}: {wins[m]} of {inputs}")


if __name__ == "__main__":
    main()
