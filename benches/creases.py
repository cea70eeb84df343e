#!/usr/bin/env python3
"""The crease metric: error and point count near the ground-truth mesh's sharp edges.

    cargo build --release --features cli
    python3 benches/creases.py [--bench ../shared/bench] [--cli target/release/cloud-dictionary] [--band 0.03]

A mesh edge is sharp when its two faces' normals differ by more than 30 degrees. The band
is every place within `--band` (default 0.03, the largest noise level, in the unit-sphere
frame) of a sharp edge. For each development input the script denoises with the command
line's defaults and, as the reference, projects with a PCA plane at the setting
`peers.json` selected for that input (k nearest neighbours, passes; the projection written
here, so it is this script's PCA plane at the peer's setting). Within the band it reports
the mean squared point-to-mesh distance of the points (x1e4) and their number relative to
the clean cloud's (the input's is shown too): issue 14 asks for an error at or below the
PCA plane's and at least 80% of the input's points kept.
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
from sparse_track import pca_plane  # noqa: E402
from tangential import load_metrics  # noqa: E402

SHARP_DEGREES = 30.0
STEP = 0.002


def crease_samples(vertices, faces):
    """Points every STEP along the mesh's sharp edges."""
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    normals /= np.maximum(np.linalg.norm(normals, axis=1), 1e-300)[:, None]
    edges = {}
    for f, face in enumerate(faces):
        for a, b in ((face[0], face[1]), (face[1], face[2]), (face[2], face[0])):
            edges.setdefault((min(a, b), max(a, b)), []).append(f)
    cos_limit = np.cos(np.radians(SHARP_DEGREES))
    samples = []
    for (a, b), adjacent in edges.items():
        if len(adjacent) == 2 and normals[adjacent[0]] @ normals[adjacent[1]] < cos_limit:
            length = np.linalg.norm(vertices[b] - vertices[a])
            t = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / STEP)) + 1))
            samples.append(vertices[a] + t[:, None] * (vertices[b] - vertices[a]))
    return np.vstack(samples) if samples else np.zeros((0, 3))


def band_scores(points, creases, band, metrics, truth):
    """(points in the band, their mean squared distance to the mesh)."""
    near = cKDTree(creases).query(points)[0] <= band
    if not near.any():
        return 0, float("nan")
    return int(near.sum()), float(np.mean(metrics.point_to_mesh_sq(points[near], truth)))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bench", default="../shared/bench")
    parser.add_argument("--cli", default="target/release/cloud-dictionary")
    parser.add_argument("--band", type=float, default=0.03)
    args = parser.parse_args()
    dev = load_metrics(os.path.join(args.bench, "dev", "metrics.py"))
    with open(os.path.join(args.bench, "dev", "peers.json")) as f:
        peers = json.load(f)
    print(f"Band: within {args.band} of an edge with a dihedral angle over {SHARP_DEGREES:.0f} degrees.\n")
    print("| input | sharp-edge length | clean points in band | input: points / error | defaults: points / error | PCA plane (setting): points / error |")
    print("|---|---:|---:|---|---|---|")
    kept, lower = 0, 0
    total = 0
    with tempfile.TemporaryDirectory() as tmp:
        for shape in ("boot", "cat", "scorpion"):
            vertices, faces = dev.read_mesh(os.path.join(dev.shape_dir(shape), "mesh.ply"))
            vertices, faces = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
            creases = crease_samples(vertices, faces)
            length = STEP * max(len(creases) - 1, 0)
            for track in ("verts", "poisson50k"):
                truth = dev.load_gt(shape, track)
                clean_count, _ = band_scores(truth.clean, creases, args.band, dev, truth)
                for sigma in ("0.01", "0.02", "0.03"):
                    source = dev.noisy_path(shape, track, float(sigma))
                    noisy = dev.load_points(source)
                    out = os.path.join(tmp, f"{shape}_{track}_{sigma}.xyz")
                    subprocess.run([args.cli, "denoise", source, "-o", out, "-q"], check=True)
                    setting = peers["results"][shape][track][sigma]["pca_plane"]["best"]["params"]
                    reference = pca_plane(noisy, int(setting["k"]), int(setting["iters"]))
                    rows = [band_scores(p, creases, args.band, dev, truth) for p in (noisy, dev.load_points(out), reference)]
                    cells = [f"{n / clean_count:.2f} / {e * 1e4:.3f}" for n, e in rows]
                    total += 1
                    kept += rows[1][0] >= 0.8 * rows[0][0]
                    lower += rows[1][1] <= rows[2][1]
                    print(
                        f"| {shape} {track} {sigma} | {length:.2f} | {clean_count} | {cells[0]} | {cells[1]} | "
                        f"(k={setting['k']}, {setting['iters']}) {cells[2]} |",
                        flush=True,
                    )
    print(f"\nError at or below the PCA plane's in the band: {lower} of {total} inputs;")
    print(f"at least 80% of the input's points kept in the band: {kept} of {total}.")


if __name__ == "__main__":
    main()
