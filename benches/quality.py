#!/usr/bin/env python3
"""Runs the shared denoising benchmark and scores it with the benchmark's own scorer.

    python3 benches/quality.py [--data ../shared/bench] [--ablations] [--write docs/benchmarks.md]

Without --ablations it runs the crate's defaults three times (scores are deterministic;
seconds are the median of the three runs) and prints them side by side with the peers'
rows of `../docs/targets.md` (next to the data folder). With --ablations it runs each row
of the ablation table once (one override each: the flags of
`cargo run --release --example bench_quality -- --help`). Each run is `cargo run --release --example bench_quality` on
the three noisy bunnies, each output is scored with `metrics.py` (needs numpy and scipy):
P2F, P2M (bidirectional), Chamfer (x1e4) and the run time. Run it with
RAYON_NUM_THREADS=2 for the 2-core figures. With --write the table replaces the text
between the `<!-- quality:defaults:begin -->` / `...:end -->` (or `quality:ablations`)
markers of the given file.
"""
import argparse
import os
import re
import subprocess
import sys

ABLATIONS = [
    ("defaults (learned, cosine N=25, M=25, L=4, OMP)", []),
    ("axiomatic cosines", ["--dictionary", "axiomatic"]),
    ("PCA-plane projection (no dictionary)", ["--dictionary", "plane"]),
    ("Legendre basis, N=25", ["--basis", "legendre", "--basis-size", "5"]),
    ("Zernike basis, N=25", ["--basis", "zernike", "--basis-size", "25"]),
    ("FISTA LASSO, lambda = 2.5 sigma", ["--lasso", "2.5"]),
    ("OMP stopped at the paper's 1.1 sigma^2 target", ["--stop-target", "1.1"]),
    ("Euclidean patches", ["--neighbourhood", "euclidean"]),
    ("raw PCA frames", ["--raw-frames"]),
    ("farthest-point cover, 1 round", ["--fps", "1"]),
    ("farthest-point cover, 2 rounds", ["--fps", "2"]),
    ("normal-only update (no tangential step)", ["--no-tangential"]),
    ("1 pass", ["--passes", "1"]),
    ("3 passes", ["--passes", "3"]),
    ("no fit weights (gamma = 0)", ["--fit-weight", "0"]),
    ("plain mean (no robust averaging)", ["--no-robust"]),
    ("M = 16", ["--atoms", "16"]),
    ("M = 36", ["--atoms", "36"]),
    ("L = 2", ["--sparsity", "2"]),
    ("L = 8", ["--sparsity", "8"]),
]

LEVELS = ["0.01", "0.02", "0.03"]


def run(data, out, flags):
    cmd = ["cargo", "run", "--quiet", "--release", "--example", "bench_quality", "--", "--data", data, "--out", out]
    text = subprocess.run(cmd + flags, check=True, capture_output=True, text=True).stdout
    seconds = {}
    for line in text.splitlines():
        m = re.match(r"\| noisy_s(0\.0\d) \|", line)
        if m:
            seconds[m.group(1)] = float(line.split("|")[6])
    return seconds


def side_by_side(rows, targets_path):
    """The crate's rows after each level's noisy-input row of the peers' table."""
    peers = {level: [] for level in LEVELS}
    for line in open(targets_path).read().splitlines():
        m = re.match(r"\| (\d)% \| (.+)$", line)
        if m and f"0.0{m.group(1)}" in peers:
            peers[f"0.0{m.group(1)}"].append(line.replace("**", ""))
    out = "| noise | method | P2F | P2M | CD | seconds (2 cores) |\n|---|---|---:|---:|---:|---:|\n"
    for level in LEVELS:
        pct = f"{float(level) * 100:.0f}%"
        lines = peers[level]
        out += "".join(l + "\n" for l in lines[:1])  # the noisy input
        for _, l, p2f, p2m, cd, s in (r for r in rows if r[1] == level):
            out += f"| {pct} | **cloud-dictionary, automatic defaults** | **{p2f:.3f}** | **{p2m:.3f}** | **{cd:.3f}** | {s:.2f} |\n"
        out += "".join(l + "\n" for l in lines[1:])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="../shared/bench")
    ap.add_argument("--out", default="target/bench-quality")
    ap.add_argument("--ablations", action="store_true")
    ap.add_argument("--write", default=None)
    args = ap.parse_args()
    sys.path.insert(0, args.data)
    import metrics  # the benchmark's scorer

    gt = metrics.GroundTruth()
    configs = ABLATIONS if args.ablations else ABLATIONS[:1]
    repeats = 1 if args.ablations else 3
    rows = []
    for name, overrides in configs:
        out = os.path.join(args.out, re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-"))
        runs = [run(args.data, out, overrides) for _ in range(repeats)]
        for level in LEVELS:
            seconds = sorted(r[level] for r in runs)[len(runs) // 2]
            pts = metrics.load_points(os.path.join(out, f"denoised_s{level}.xyz"))
            m = metrics.evaluate(pts, gt)
            rows.append((name, level, m["p2f"] * 1e4, m["p2m_bidir"] * 1e4, m["cd"] * 1e4, seconds))
            print(f"{name:50s} {level}  P2F {rows[-1][2]:.3f}  P2M {rows[-1][3]:.3f}  CD {rows[-1][4]:.3f}  "
                  f"{seconds} s", file=sys.stderr)
    if args.ablations:
        header = "| configuration | noise | P2F | P2M | CD | seconds |\n|---|---|---:|---:|---:|---:|\n"
        table = header + "".join(
            f"| {n} | {float(l) * 100:.0f}% | {p2f:.3f} | {p2m:.3f} | {cd:.3f} | {s:.2f} |\n"
            for n, l, p2f, p2m, cd, s in rows
        )
    else:
        table = side_by_side(rows, os.path.join(args.data, "..", "docs", "targets.md"))
    print(table)
    if args.write:
        key = "ablations" if args.ablations else "defaults"
        text = open(args.write).read()
        begin, end = f"<!-- quality:{key}:begin -->", f"<!-- quality:{key}:end -->"
        if begin not in text or end not in text:
            sys.exit(f"{args.write} has no {begin} ... {end} markers")
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        open(args.write, "w").write(head + begin + "\n" + table + end + tail)


if __name__ == "__main__":
    main()
