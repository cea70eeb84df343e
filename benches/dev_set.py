#!/usr/bin/env python3
"""The defaults on the development set, beside the classical peers' oracle-tuned rows.

    cargo build --release --features cli
    python3 benches/dev_set.py [--bench ../shared/bench] [--cli target/release/cloud-dictionary]
                               [--only TEXT] [--flags "--whole-balls ..."]

Denoises the bunny benchmark's three inputs and the development set's eighteen (boot,
cat, scorpion; mesh vertices and 50,000 Poisson-disk samples; 1/2/3% noise) with the
command line's defaults, scores each output with its benchmark's `metrics.py` (numpy and
scipy needed) and prints a Markdown table: the estimated noise against the truth, P2F, P2M
(both directions) and Chamfer x1e4, and for the development set the best point-cloud peer
of `peers.json` for each metric (PCA plane, jet, bilateral, APSS; each tuned per input on
the ground truth, so an upper bound on what it can do). The stragglers column: the input
points at least 3σ off the mesh, their mean distance to it after denoising (in σ) and
their share of the output's P2F. Then the counts of inputs where the defaults are at or
below that peer. Nothing is tuned here: the truth only scores. `--only` keeps the inputs
whose name contains the text; `--flags` passes more arguments to `denoise` (ablations).
Set RAYON_NUM_THREADS=2 for the 2-core times (the outputs do not depend on it).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from tangential import load_metrics  # noqa: E402

POINT_CLOUD_PEERS = ("pca_plane", "cgal_jet", "cgal_bilateral", "meshlab_apss")
METRICS = ("p2f", "p2m_bidir", "cd")


def best_peers(peers, shape, track, sigma):
    """The best point-cloud peer's (name, value) per metric, among their P2M-selected settings."""
    rows = peers["results"][shape][track][sigma]
    best = {}
    for name in POINT_CLOUD_PEERS:
        row = rows.get(name)
        if not row or row.get("error") or not row.get("best"):
            continue
        metrics = row["best"]["metrics"]
        for key in METRICS:
            if key not in best or metrics[key] < best[key][1]:
                best[key] = (name, metrics[key])
    return best


def inputs(bench):
    """(name, input path, true sigma, scorer, ground truth, peer key) for every input."""
    bunny = load_metrics(os.path.join(bench, "metrics.py"))
    truth = bunny.GroundTruth()
    for s in ("0.01", "0.02", "0.03"):
        yield f"bunny {s}", os.path.join(bench, "inputs", f"noisy_s{s}.xyz"), float(s), bunny, truth, None
    dev = load_metrics(os.path.join(bench, "dev", "metrics.py"))
    for shape in ("boot", "cat", "scorpion"):
        for track in ("verts", "poisson50k"):
            truth = dev.load_gt(shape, track)
            for s in ("0.01", "0.02", "0.03"):
                path = dev.noisy_path(shape, track, float(s))
                yield f"{shape} {track} {s}", path, float(s), dev, truth, (shape, track, s)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bench", default="../shared/bench")
    parser.add_argument("--cli", default="target/release/cloud-dictionary")
    parser.add_argument("--only", default="", help="only the inputs whose name contains this")
    parser.add_argument("--flags", default="", help="more arguments for `denoise`, space-separated")
    args = parser.parse_args()
    with open(os.path.join(args.bench, "dev", "peers.json")) as f:
        peers = json.load(f)
    print(
        "| input | noise estimate / true | seconds | P2F | P2M | Chamfer | stragglers: points, after / σ, P2F share "
        "| best peer P2F | best peer P2M | best peer Chamfer |"
    )
    print("|---|---:|---:|---:|---:|---:|---|---|---|---|")
    wins = {key: 0 for key in METRICS}
    compared = 0
    worst_noise = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, source, sigma, metrics, truth, key in inputs(args.bench):
            if args.only not in name:
                continue
            out = os.path.join(tmp, name.replace(" ", "_") + ".xyz")
            report_path = out + ".json"
            start = time.perf_counter()
            command = [args.cli, "denoise", source, "-o", out, "--report", report_path, "-q"]
            subprocess.run(command + args.flags.split(), check=True)
            seconds = time.perf_counter() - start
            with open(report_path) as f:
                report = json.load(f)
            denoised = metrics.load_points(out)
            result = metrics.evaluate(denoised, truth)
            before = metrics.point_to_mesh_sq(metrics.load_points(source), truth)
            after = metrics.point_to_mesh_sq(denoised, truth)
            far = before >= (3 * sigma) ** 2
            stragglers = (
                f"{far.sum()}, {np.sqrt(after[far]).mean() / sigma:.2f}, {after[far].sum() / after.sum():.3f}"
                if far.any()
                else "0"
            )
            ratio = report["noise"] / sigma
            group = name.split()[0] if key is None else f"dev {key[1]}"
            worst_noise[group] = max(worst_noise.get(group, 0.0), abs(ratio - 1.0))
            cells = [f"{ratio:.3f}", f"{seconds:.2f}"] + [f"{result[m] * 1e4:.3f}" for m in METRICS] + [stragglers]
            if key is None:
                cells += ["", "", ""]
            else:
                best = best_peers(peers, *key)
                compared += 1
                for m in METRICS:
                    peer, value = best[m]
                    won = result[m] <= value
                    wins[m] += won
                    cells.append(f"{'**' if won else ''}{peer} {value * 1e4:.3f}{'**' if won else ''}")
            print(f"| {name} | " + " | ".join(cells) + " |", flush=True)
    print(f"\nAt or below the best point-cloud peer (bold) on {compared} development inputs:")
    for m in METRICS:
        print(f"- {m}: {wins[m]} of {compared}")
    print("\nLargest relative error of the noise estimate:")
    for group, error in worst_noise.items():
        print(f"- {group}: {error * 100:.1f}%")


if __name__ == "__main__":
    main()
