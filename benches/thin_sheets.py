#!/usr/bin/env python3
"""Thin parts: two parallel sheets a small gap apart, denoised with the defaults.

    cargo build --release --features cli
    python3 benches/thin_sheets.py [--cli target/release/cloud-dictionary] [--seeds N]
                                   [--offset Z] [--flags "--patches-per-point 50 ..."]

Two unit squares, `z = 0` and `z = gap`, each sampled on a jittered grid of spacing 0.02
(2,500 points per sheet), with seeded Gaussian noise along `z`. For each gap and noise
level the script denoises the cloud with the command line's defaults and reports, for
each sheet's points, the mean squared distance to its own plane before and after
(x1e4, points within 0.1 of the squares' edges left out), and whether both sheets came out
better than they went in. A run that merges the sheets pulls both towards the middle,
which the after-to-before ratio shows above 1. With `--seeds N` each case is drawn again
under N seeds (the first is the table's) and a last column counts the draws where both
sheets came out better; `--offset` moves both sheets along `z` (against the covering's
cubes, which start at the origin); `--flags` passes more arguments to `denoise`.
"""
import argparse
import json
import os
import shlex
import subprocess
import tempfile

import numpy as np

SPACING = 0.02
GAPS = (0.03, 0.05, 0.1)
LEVELS = (0.005, 0.01)


def sheets(gap, sigma, seed):
    rng = np.random.default_rng(seed)
    g = np.arange(0.0, 1.0, SPACING) + SPACING / 2
    u, v = [a.ravel() for a in np.meshgrid(g, g)]
    layers = []
    for height in (0.0, gap):
        jitter = rng.uniform(-0.3, 0.3, size=(len(u), 2)) * SPACING
        z = height + sigma * rng.normal(size=len(u))
        layers.append(np.c_[u + jitter[:, 0], v + jitter[:, 1], z])
    return np.vstack(layers), len(u)


def denoise_sheets(cli, flags, tmp, gap, sigma, seed, offset):
    """(estimate, [(before, after) per sheet]) for the two sheets drawn under `seed`,
    moved by `offset` along `z`."""
    points, per_sheet = sheets(gap, sigma, seed)
    points[:, 2] += offset
    source = os.path.join(tmp, "sheets.xyz")
    out, report_path = source + ".out.xyz", source + ".json"
    np.savetxt(source, points, fmt="%.17g")
    subprocess.run([cli, "denoise", source, "-o", out, "--report", report_path, "-q", *flags], check=True)
    with open(report_path) as f:
        estimate = json.load(f)["noise"]
    result = np.loadtxt(out)
    errors = []
    for k, height in enumerate((0.0, gap)):
        part = slice(k * per_sheet, (k + 1) * per_sheet)
        inside = np.all((points[part, :2] > 0.1) & (points[part, :2] < 0.9), axis=1)
        before = np.mean((points[part][inside, 2] - height - offset) ** 2)
        after = np.mean((result[part][inside, 2] - height - offset) ** 2)
        errors.append((before, after))
    return estimate, errors


def both_better(errors):
    """Whether every sheet's error after is below its error before."""
    return all(after < before for before, after in errors)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cli", default="target/release/cloud-dictionary")
    parser.add_argument("--seeds", type=int, default=1, help="draws of each case (the first is the table's)")
    parser.add_argument("--offset", type=float, default=0.0, help="moves both sheets along z")
    parser.add_argument("--flags", default="", help="more arguments to denoise")
    args = parser.parse_args()
    flags = shlex.split(args.flags)
    header = "| gap | σ | gap / σ | noise estimate / true | lower sheet: before → after | upper sheet: before → after | both better |"
    rule = "|---:|---:|---:|---:|---|---|---|"
    if args.seeds > 1:
        header += f" both better, {args.seeds} draws |"
        rule += "---:|"
    print(header)
    print(rule)
    with tempfile.TemporaryDirectory() as tmp:
        for gap in GAPS:
            for sigma in LEVELS:
                first = int(gap * 1000) + int(sigma * 1e4)
                draws = [first + 7919 * k for k in range(max(args.seeds, 1))]
                results = [denoise_sheets(args.cli, flags, tmp, gap, sigma, seed, args.offset) for seed in draws]
                estimate, errors = results[0]
                better = both_better(errors)
                cells = [f"{before * 1e4:.3f} → {after * 1e4:.3f}" for before, after in errors]
                line = (
                    f"| {gap} | {sigma} | {gap / sigma:.0f} | {estimate / sigma:.3f} | "
                    + " | ".join(cells)
                    + f" | {'yes' if better else '**no**'} |"
                )
                if args.seeds > 1:
                    wins = sum(both_better(e) for _, e in results)
                    line += f" {wins} of {len(results)} |"
                print(line, flush=True)


if __name__ == "__main__":
    main()
