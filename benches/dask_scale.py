#!/usr/bin/env python3
"""Dask against one process: the same out-of-core run of a synthetic cloud, on a Dask
LocalCluster of single-thread worker processes and in one process with as many threads,
in alternating rounds; wall time, peak memory, retried tasks, and whether the outputs are
the same bytes.

    cargo build --release --features cli --example bench_scale
    pip install ./python "dask[distributed]"
    python3 benches/dask_scale.py --points 10000000 --work-dir DIR

The input is `bench_scale`'s bumpy sphere (noise 0.005) written once as a binary PLY in
`--work-dir`. The one-process run is the command line's `denoise --out-of-core` with
`--threads W`; its peak is the process's (`ru_maxrss`). The Dask run is
`cloud_dictionary.dask.denoise_file` in a fresh Python process driving a LocalCluster of
W worker processes with one thread each (the plan is measured in the driving process with
W threads); the worker peak is each worker process's `VmHWM`, the driver's its own.
Prints a Markdown table, and with `--json FILE` writes every figure, the per-task times
and loads included (for the cost model of `docs/scaling.md`).

    python3 benches/dask_scale.py --points 1000000 --halo-sizes 62500,125000,250000,500000,1000000

runs only the one-process run, once per tile size, and prints the halos' overhead for
each: the points loaded and the patches fitted over all tile stages per point and stage,
minus one (`load_factor`, `patch_factor` of the report).

    python3 benches/dask_scale.py --model RUN.json [--halo HALO.json] --predict 1000000000 --workers-list 1,10,100,1000

fits the cost model of `docs/scaling.md` to a Dask run's JSON (each task's time against
its patches, stage by stage; the serial preparing and writing per point) and predicts the
wall time of a cloud of `--predict` points like it on each worker count, at tile sizes
around the run's: the run's halo overhead (patches per point and stage, minus one)
scaled by the ratio of the overheads a `--halo-sizes` JSON measured at each size and at
the run's when it has the run's size with an overhead, else by the tile's side (one over
the square root of its points).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def peak_of_status() -> int:
    """This process's peak resident memory in bytes (Linux `VmHWM`)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def dask_child(args) -> None:
    """The Dask run, in a process of its own; prints one JSON line."""
    from distributed import Client, LocalCluster

    from cloud_dictionary import dask as cdd

    cluster = LocalCluster(
        n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
    )
    with Client(cluster) as client:
        start = time.perf_counter()
        result = cdd.denoise_file(
            args.input, args.output, client=client, folder=args.folder, points_per_tile=args.points_per_tile
        )
        wall = time.perf_counter() - start
        workers = client.run(peak_of_status)
    cluster.close()
    print(
        json.dumps(
            {
                "seconds": wall,
                "prepare_seconds": result.prepare_seconds,
                "finish_seconds": result.finish_seconds,
                "worker_peaks": sorted(workers.values()),
                "driver_peak": peak_of_status(),
                "tasks": result.tasks,
                "retried": result.retried,
                "report": result.report,
                "tile_points": result.tile_points,
                "history": result.history,
            }
        )
    )


def run_single(cli, args, output):
    """The one-process run; its wall time, peak and report."""
    report = os.path.join(args.work_dir, "single-report.json")
    folder = os.path.join(args.work_dir, "single-tiles")
    os.makedirs(folder, exist_ok=True)
    start = time.perf_counter()
    child = subprocess.Popen(
        [cli, "denoise", args.input, "-o", output, "--out-of-core", *tile_points(args, "--tile-points"),
         "--work-dir", folder, "--threads", str(args.workers), "-q", "--report", report]
    )
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    if status != 0:
        sys.exit(f"the one-process run failed ({status})")
    with open(report) as f:
        return {"seconds": wall, "peak": usage.ru_maxrss * 1024, "report": json.load(f)}


def tile_points(args, flag):
    """A command's tile size option `flag` (none: the run's automatic choice)."""
    return [] if args.points_per_tile is None else [flag, str(args.points_per_tile)]


def run_dask(args, output):
    folder = os.path.join(args.work_dir, "dask-tiles")
    size = tile_points(args, "--points-per-tile")
    child = subprocess.run(
        [sys.executable, __file__, "--dask-child", "--input", args.input, "--output", output, "--folder", folder,
         *size, "--workers", str(args.workers), "--work-dir", args.work_dir],
        check=True, capture_output=True, text=True,
        env={**os.environ, "RAYON_NUM_THREADS": str(args.workers)},
    )
    return json.loads(child.stdout.strip().splitlines()[-1])


def halo_table(args) -> None:
    """The one-process run at each tile size: its halos' overhead and time."""
    print(f"| points per tile ({args.points:,} points) | tiles | loaded per point and stage | patches per point and stage | wall (s) | peak (MiB) |")
    print("|---:|---:|---:|---:|---:|---:|")
    rows = []
    for size in (int(s) for s in args.halo_sizes.split(",")):
        args.points_per_tile = size
        run = run_single(args.cli, args, os.path.join(args.work_dir, "single.ply"))
        ooc = run["report"]["out_of_core"]
        rows.append({"points_per_tile": size, **run})
        print(f"| {size:,} | {ooc['tiles']} | {ooc['load_factor']:.3f} | {ooc['patch_factor']:.3f} | "
              f"{run['seconds']:.1f} | {run['peak'] / (1 << 20):,.0f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f)


def cost_model(args) -> None:
    """Fits the cost model to a Dask run and predicts larger runs (`docs/scaling.md`)."""
    import math

    with open(args.model) as f:
        run = json.load(f)
    dask = run["dask"][-1]
    n = run["args"]["points"]
    stages = []
    # Tasks of balanced tiles have similar sizes, too close together to fit an intercept:
    # the model is a cost per patch, stage by stage, its spread the relative residuals.
    print("| stage | tasks | µs per patch, one core | relative residual, median (largest) |")
    print("|---|---:|---:|---:|")
    for s, outcomes in enumerate(dask["history"], start=1):
        xs = [o["patches"] for o in outcomes]
        ys = [o["seconds"] for o in outcomes]
        b = sum(ys) / sum(xs)
        residuals = [abs(y / (b * x) - 1) for x, y in zip(xs, ys) if x > 0]
        stages.append((0.0, b))
        print(f"| {s} | {len(xs)} | {b * 1e6:.2f} | {statistics.median(residuals):.1%} ({max(residuals):.1%}) |")
    plan = dask["report"]["stage_seconds"]["estimate"] + dask["report"]["stage_seconds"]["learn"]
    bucket = (dask["prepare_seconds"] - plan) / n
    write = dask["finish_seconds"] / n
    print(f"\npreparing: plan {plan:.1f} s + {bucket * 1e6:.2f} µs per point (survey, bucketing); "
          f"writing: {write * 1e6:.2f} µs per point")
    size0, factor0 = dask["report"]["points_per_tile"], dask["report"]["patch_factor"]
    halos = {}
    if args.halo:
        with open(args.halo) as f:
            halos = {r["points_per_tile"]: r["report"]["out_of_core"]["patch_factor"] for r in json.load(f)}
    reference = halos.get(size0)
    if reference is None or reference <= 1.0:
        # No overhead measured at the run's size to scale from: the overhead falls with the
        # tile's side, as one over the square root of its points.
        sizes = [size0 // 4, size0 // 2, size0, 2 * size0, 4 * size0]
        overheads = {s: (factor0 - 1.0) * math.sqrt(size0 / s) for s in sizes}
    else:
        overheads = {s: (factor0 - 1.0) * (m - 1.0) / (reference - 1.0) for s, m in halos.items() if m > 1.0}
    workers = [int(w) for w in args.workers_list.split(",")]
    print(f"\n| points per tile | patches per point and stage | " + " | ".join(f"{w} workers" for w in workers) + " |")
    print("|---:|---:|" + "---:|" * len(workers))
    for size, overhead in sorted(overheads.items()):
        factor = 1.0 + overhead
        tiles = math.ceil(args.predict / size)
        cells = []
        for w in workers:
            rounds = math.ceil(tiles / w)
            tiling = sum(rounds * (a + b * size * factor) for a, b in stages)
            total = plan + (bucket + write) * args.predict + tiling
            cells.append(f"{total / 3600:,.1f} h ({tiling / total:.0%} tiles)")
        print(f"| {size:,} | {factor:.3f} | " + " | ".join(cells) + " |")


def same_bytes(a: str, b: str) -> bool:
    with open(a, "rb") as f, open(b, "rb") as g:
        while True:
            x, y = f.read(1 << 24), g.read(1 << 24)
            if x != y:
                return False
            if not x:
                return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--points-per-tile", type=int, help="default: the run's automatic choice")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--workers-list", default="1,10,100,1000", help="with --model: worker counts")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--work-dir", default=".")
    parser.add_argument("--cli", default=os.path.join(ROOT, "target/release/cloud-dictionary"))
    parser.add_argument("--bench-scale", default=os.path.join(ROOT, "target/release/examples/bench_scale"))
    parser.add_argument("--json")
    parser.add_argument("--halo-sizes", help="comma-separated tile sizes: the halos' overhead of each")
    parser.add_argument("--model", help="a Dask run's JSON (--json) to fit the cost model to")
    parser.add_argument("--halo", help="with --model: a --halo-sizes JSON")
    parser.add_argument("--predict", type=int, default=1_000_000_000)
    parser.add_argument("--dask-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--input", help=argparse.SUPPRESS)
    parser.add_argument("--output", help=argparse.SUPPRESS)
    parser.add_argument("--folder", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.dask_child:
        return dask_child(args)
    if args.model:
        return cost_model(args)
    os.makedirs(args.work_dir, exist_ok=True)
    args.input = os.path.join(args.work_dir, f"input-{args.points}.ply")
    if not os.path.exists(args.input):
        subprocess.run([args.bench_scale, "--one", str(args.points), "--write", args.input], check=True)
    if args.halo_sizes:
        return halo_table(args)
    singles, dasks = [], []
    single_out, dask_out = os.path.join(args.work_dir, "single.ply"), os.path.join(args.work_dir, "dask.ply")
    for r in range(args.rounds):
        singles.append(run_single(args.cli, args, single_out))
        print(f"round {r + 1}: one process {singles[-1]['seconds']:.1f} s", file=sys.stderr)
        dasks.append(run_dask(args, dask_out))
        print(f"round {r + 1}: dask {dasks[-1]['seconds']:.1f} s", file=sys.stderr)
    identical = same_bytes(single_out, dask_out)
    s = statistics.median(x["seconds"] for x in singles)
    d = statistics.median(x["seconds"] for x in dasks)
    last = dasks[-1]
    mib = 1 << 20
    size = last["report"]["points_per_tile"]
    print(f"| run ({args.points:,} points, tiles of {size:,}, {args.workers} cores) | wall (s) | peak memory (MiB) | tasks retried |")
    print("|---|---:|---:|---:|")
    print(f"| one process, {args.workers} threads | {s:.1f} | {max(x['peak'] for x in singles) / mib:,.0f} | – |")
    peaks = " / ".join(f"{p / mib:,.0f}" for p in last["worker_peaks"])
    print(f"| Dask, {args.workers} single-thread workers | {d:.1f} | workers {peaks}, driver {last['driver_peak'] / mib:,.0f} | {last['retried']} of {last['tasks']} |")
    print(f"\nthroughput Dask / one process: {s / d:.3f}; outputs identical: {identical}; "
          f"load factor {last['report']['load_factor']:.3f}; tiles {last['report']['tiles']}; "
          f"Dask prepare {last['prepare_seconds']:.1f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "single": singles, "dask": dasks, "identical": identical}, f)


if __name__ == "__main__":
    main()
