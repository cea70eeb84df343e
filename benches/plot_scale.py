"""Log-log plot of the scaling benchmark: wall time and peak memory against the points.

    RAYON_NUM_THREADS=2 cargo run --release --example bench_scale -- --points 35000,100000,300000,1000000 --csv scale.csv
    python3 benches/plot_scale.py scale.csv docs/scaling.png

Reads the lines `mode,points,seconds,peak_rss_bytes,p2f_before,p2f_after` that
`bench_scale --csv` appends (the last line of each mode and size wins) and draws one
series per mode (untiled, `--tiled P`, `--out-of-core P`), with a dashed line proportional to the points through the smallest
untiled run (linear cost).
"""

import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def label_of(mode):
    """The legend of a mode: `untiled`, `tiled:P` or `out-of-core:P`."""
    if mode == "untiled":
        return "untiled"
    kind, points = mode.split(":")
    where = "tiled in memory" if kind == "tiled" else "out of core (files)"
    return f"{where}, about {int(points):,} points per tile"


def main(source, target):
    rows = {}
    with open(source, newline="") as f:
        for mode, points, seconds, rss, _before, _after in csv.reader(f):
            rows[(mode, int(points))] = (float(seconds), float(rss) / 2**20)
    modes = sorted({mode for mode, _ in rows}, key=lambda m: (m != "untiled", m))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for axis, column, label in [(axes[0], 0, "wall time (s)"), (axes[1], 1, "peak RSS (MiB)")]:
        for mode in modes:
            sizes = sorted(n for m, n in rows if m == mode)
            values = [rows[(mode, n)][column] for n in sizes]
            name = label_of(mode)
            axis.plot(sizes, values, marker="o", label=name)
        base = sorted(n for m, n in rows if m == "untiled")
        if base:
            n0, v0 = base[0], rows[("untiled", base[0])][column]
            top = max(n for _, n in rows)
            axis.plot([n0, top], [v0, v0 * top / n0], "k--", linewidth=1, label="proportional to points")
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("points")
        axis.set_ylabel(label)
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=8)
    axes[0].set_title("Time against points (2 threads)")
    axes[1].set_title("Peak memory against points")
    fig.tight_layout()
    fig.savefig(target, dpi=110)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_scale.py SCALE.csv OUT.png")
    main(sys.argv[1], sys.argv[2])
