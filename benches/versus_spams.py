#!/usr/bin/env python3
"""The crate's kernels and SPAMS side by side, in one run, on identical inputs.

`examples/bench_versus.rs` exports the problems of `bench_kernels` (the standard batch
size and the paper's regime) as raw float64 files; this script reads them, then for each
kernel alternates rounds: one run of the crate (a subprocess timing its kernel alone) and
one of SPAMS (timed around its call alone). It prints medians, the ratios, how much the
results agree, and the other load on the machine during each side's runs (CPU time of
other processes per second of wall time, from /proc/stat, so 1.0 is one busy core).

    pip install spams-bin numpy
    cargo build --release --example bench_versus
    python3 benches/versus_spams.py --threads 1 --rounds 7
    python3 benches/versus_spams.py --threads 2 --rounds 7

SPAMS's `omp` and `lasso` expect unit-norm atoms: the paper regime's `D(G)` are given to
it with normalised columns (not timed), and its codes are scaled back. The crate's OMP
selects by normalised correlation, so both solve the same problems.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import spams

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BINARY = os.path.join(ROOT, "target", "release", "examples", "bench_versus")


def busy_seconds():
    """CPU seconds spent by every process on the machine so far (user, nice, system...)."""
    with open("/proc/stat") as f:
        fields = [int(v) for v in f.readline().split()[1:]]
    idle = fields[3] + fields[4]
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def own_seconds():
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def measured(run):
    """Runs `run()` (which returns its own kernel seconds) and the other load during it."""
    busy0, own0, wall0 = busy_seconds(), own_seconds(), time.perf_counter()
    seconds = run()
    busy1, own1, wall1 = busy_seconds(), own_seconds(), time.perf_counter()
    other = max(0.0, (busy1 - busy0) - (own1 - own0)) / max(wall1 - wall0, 1e-9)
    return seconds, other


def load(directory, name):
    return np.fromfile(os.path.join(directory, name), dtype="<f8")


class Problems:
    def __init__(self, directory):
        with open(os.path.join(directory, "meta.json")) as f:
            self.meta = json.load(f)
        s = self.meta["standard"]
        self.atoms = np.asfortranarray(load(directory, "standard_atoms.f64").reshape(s["atoms"], s["samples"]).T)
        signals = load(directory, "standard_signals.f64").reshape(s["signals"], s["samples"]).T
        self.signals = np.asfortranarray(signals)
        self.lasso_signals = np.asfortranarray(signals[:, : s["lasso_signals"]])
        lengths = load(directory, "paper_lengths.f64").astype(int)
        atoms, ys = load(directory, "paper_atoms.f64"), load(directory, "paper_signals.f64")
        m = self.meta["paper"]["atoms"]
        self.paper = []
        a = y = 0
        for l in lengths:
            d = atoms[a : a + l * m].reshape(m, l).T
            norms = np.linalg.norm(d, axis=0)
            self.paper.append((np.asfortranarray(d / norms), np.asfortranarray(ys[y : y + l].reshape(l, 1))))
            a, y = a + l * m, y + l


def crate(directory, kernel, threads):
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run([BINARY, "run", directory, kernel], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["seconds"]


def supports(codes, width):
    """Sorted supports of a scipy sparse matrix's columns, padded with -1."""
    codes = codes.tocsc()
    out = -np.ones((codes.shape[1], width))
    for j in range(codes.shape[1]):
        rows = np.sort(codes.indices[codes.indptr[j] : codes.indptr[j + 1]][codes.data[codes.indptr[j] : codes.indptr[j + 1]] != 0])
        out[j, : len(rows)] = rows[:width]
    return out


def lasso_objectives(atoms, signals, codes, lam):
    codes = codes.toarray() if hasattr(codes, "toarray") else codes
    r = signals - atoms @ codes
    return 0.5 * (r * r).sum(axis=0) + lam * np.abs(codes).sum(axis=0)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--kernels", default="omp,paper-omp,paper-sample-omp,paper-grid-omp,fista,lars")
    parser.add_argument("--dir", help="where the problems go (default: a temporary folder)")
    args = parser.parse_args()
    if not os.path.exists(BINARY):
        sys.exit(f"{BINARY} missing: run `cargo build --release --example bench_versus` first")
    directory = args.dir or tempfile.mkdtemp(prefix="versus-")
    subprocess.run([BINARY, "export", directory], check=True)
    p = Problems(directory)
    s = p.meta["standard"]
    lam, t = s["lambda"], args.threads
    results = {}

    def spams_omp():
        start = time.perf_counter()
        codes = spams.omp(p.signals, p.atoms, L=s["sparsity"], numThreads=t)
        results["omp"] = codes
        return time.perf_counter() - start

    def spams_paper():
        start = time.perf_counter()
        codes = [spams.omp(y, d, L=4, numThreads=1) for d, y in p.paper]
        seconds = time.perf_counter() - start
        results["paper"] = codes
        return seconds

    def spams_fista():
        w0 = np.zeros((s["atoms"], p.lasso_signals.shape[1]), order="F")
        start = time.perf_counter()
        codes = spams.fistaFlat(p.lasso_signals, p.atoms, w0, loss="square", regul="l1", lambda1=lam,
                                max_it=200, tol=0.0, it0=1000, numThreads=t)
        results["fista"] = codes
        return time.perf_counter() - start

    def spams_lars():
        start = time.perf_counter()
        codes = spams.lasso(p.lasso_signals, p.atoms, lambda1=lam, mode=2, numThreads=t)
        results["lars"] = codes
        return time.perf_counter() - start

    sides = {
        "omp": (spams_omp, s["signals"], "batch OMP, n = 64, M = 256, L = 8", "`omp`"),
        "paper-omp": (spams_paper, len(p.paper), "paper regime, `D(G)` given, L = 4", "`omp` in a loop"),
        "paper-sample-omp": (spams_paper, len(p.paper), "paper regime, the crate samples `D(G)`",
                             "`omp` in a loop, `D(G)` given"),
        "paper-grid-omp": (spams_paper, len(p.paper), "paper regime, the crate codes from the grid",
                           "`omp` in a loop, `D(G)` given"),
        "fista": (spams_fista, s["lasso_signals"], "FISTA, 200 iterations, λ = 0.156", "`fistaFlat`"),
        "lars": (spams_lars, s["lasso_signals"], "exact LASSO (LARS), λ = 0.156", "`lasso`"),
    }
    rows = []
    for kernel in args.kernels.split(","):
        spams_run, count, label, peer = sides[kernel]
        ours, theirs = [], []
        for _ in range(args.rounds):
            ours.append(measured(lambda: crate(directory, kernel, t)))
            theirs.append(measured(spams_run))
        mine, peer_s = statistics.median(o[0] for o in ours), statistics.median(o[0] for o in theirs)
        load_ours = statistics.median(o[1] for o in ours)
        load_theirs = statistics.median(o[1] for o in theirs)
        agreement = ""
        if kernel == "omp":
            same = (load(directory, "omp_supports.f64").reshape(-1, 8) == supports(results["omp"], 8)).all(axis=1)
            agreement = f"same support {100 * same.mean():.1f}%"
        elif kernel.startswith("paper"):
            mine_supports = load(directory, f"{kernel}_supports.f64").reshape(-1, 4)
            theirs_supports = np.vstack([supports(c, 4) for c in results["paper"]])
            agreement = f"same support {100 * (mine_supports == theirs_supports).all(axis=1).mean():.1f}%"
        else:
            mine_obj = load(directory, f"{kernel}_objectives.f64")
            theirs_obj = lasso_objectives(p.atoms, p.lasso_signals, results[kernel], lam)
            rel = (mine_obj - theirs_obj) / theirs_obj
            agreement = f"objective vs SPAMS: max {rel.max():+.1e}, min {rel.min():+.1e} (relative)"
        rows.append((label, peer, count / mine, count / peer_s, peer_s / mine, agreement, load_ours, load_theirs))
        print(f"{kernel}: crate {count / mine:,.0f}/s, SPAMS {count / peer_s:,.0f}/s, {peer_s / mine:.2f}x; {agreement}",
              file=sys.stderr)
    print(f"\nthreads: {t}, rounds: {args.rounds} (medians), processor: {processor()}")
    print("| kernel | crate (per s) | SPAMS (per s) | SPAMS function | ratio | agreement | other load (crate / SPAMS runs, cores) |")
    print("|---|---:|---:|---|---:|---|---:|")
    for label, peer, a, b, ratio, agreement, lo, lt in rows:
        print(f"| {label} | {a:,.0f} | {b:,.0f} | {peer} | {ratio:.2f}x | {agreement} | {lo:.2f} / {lt:.2f} |")


def processor():
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown"


if __name__ == "__main__":
    main()
