#!/usr/bin/env python3
"""How far the tangential relaxation moves points along the surface, and what it buys.

    cargo build --release --features cli
    python3 benches/tangential.py [--bench ../shared/bench] [--cli target/release/cloud-dictionary]

Denoises the bunny benchmark's three inputs and the development set's eighteen (three
shapes, mesh vertices and Poisson-disk samples, 1/2/3% noise) with the command line's
defaults, once with the relaxation and once with `--no-relax`, each with `--normals
--report`. From each report it takes the median and 99th percentile of the tangential
move (the displacement without its component along the output normal, in units of the
input's mean spacing), and scores each output with the benchmark's `metrics.py` (P2F and
Chamfer x1e4; numpy and scipy needed). Prints a Markdown table and the geometric means of
the score ratios. Set RAYON_NUM_THREADS=2 for the 2-core figures (the outputs do not
depend on it).
"""
import argparse
import importlib.util
import json
import math
import os
import subprocess
import sys
import tempfile


def load_metrics(path):
    spec = importlib.util.spec_from_file_location(os.path.basename(os.path.dirname(path)) + "_metrics", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, os.path.dirname(path))
    spec.loader.exec_module(module)
    sys.path.pop(0)
    return module


def inputs(bench):
    """(name, input path, scorer, ground truth) for every input."""
    bunny = load_metrics(os.path.join(bench, "metrics.py"))
    truth = bunny.GroundTruth()
    for s in ("0.01", "0.02", "0.03"):
        yield f"bunny {s}", os.path.join(bench, "inputs", f"noisy_s{s}.xyz"), bunny, truth
    dev = load_metrics(os.path.join(bench, "dev", "metrics.py"))
    for shape in ("boot", "cat", "scorpion"):
        for track in ("verts", "poisson50k"):
            truth = dev.load_gt(shape, track)
            for s in ("0.01", "0.02", "0.03"):
                yield f"{shape} {track} {s}", dev.noisy_path(shape, track, float(s)), dev, truth


def run(cli, source, out, relax):
    report = out + ".json"
    command = [cli, "denoise", source, "-o", out, "--normals", "--report", report, "-q"]
    if not relax:
        command.append("--no-relax")
    subprocess.run(command, check=True)
    with open(report) as f:
        return json.load(f)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bench", default="../shared/bench")
    parser.add_argument("--cli", default="target/release/cloud-dictionary")
    args = parser.parse_args()
    print("| input | relaxation: P2F / Chamfer | tangential move median / p99 | `--no-relax`: P2F / Chamfer | tangential move median / p99 |")
    print("|---|---:|---:|---:|---:|")
    ratios = {"p2f": [], "cd": []}
    with tempfile.TemporaryDirectory() as tmp:
        for name, source, metrics, truth in inputs(args.bench):
            cells = []
            scores = []
            for relax in (True, False):
                out = os.path.join(tmp, name.replace(" ", "_") + ("_relax" if relax else "_normal") + ".xyz")
                report = run(args.cli, source, out, relax)
                result = metrics.evaluate(metrics.load_points(out), truth)
                move = report["tangential_move_in_spacings"]
                cells.append(f"{result['p2f'] * 1e4:.3f} / {result['cd'] * 1e4:.3f}")
                cells.append(f"{move['median']:.3f} / {move['p99']:.3f}")
                scores.append(result)
            for key in ratios:
                ratios[key].append(scores[0][key] / scores[1][key])
            print(f"| {name} | " + " | ".join(cells) + " |")
    for key, values in ratios.items():
        mean = math.exp(sum(math.log(v) for v in values) / len(values))
        print(f"\n{key}: relaxation / no relaxation, geometric mean {mean:.3f}, range {min(values):.3f}-{max(values):.3f}")


if __name__ == "__main__":
    main()
