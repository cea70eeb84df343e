//! Benchmark program for the sampling and pursuit kernels, in the two regimes of
//! `docs/benchmarks.md`: the paper's (thousands of small patches, each with its own
//! `D(G)`, l in 60..200, N = M = 25, L = 4) and the standard batch size (n = 64, M = 256,
//! L = 8, one fixed `D`). Prints medians over repeated runs, problems per second and the
//! support-recovery rate on planted codes.
//!
//! ```sh
//! cargo run --release --example bench_kernels                  # all cores
//! RAYON_NUM_THREADS=1 cargo run --release --example bench_kernels
//! ```

#[path = "support/problems.rs"]
mod problems;
use cloud_dictionary::{
    GridSampler, Lasso, LassoAlgorithm, LassoParams, Omp, OmpParams, Pursuit, SparseCode, Workspace,
};
use nalgebra::DMatrix;
use problems::{lasso_objective, same_support, PaperProblems, StandardProblems};
use std::time::Instant;

/// Median wall time of `runs` calls of `f`, in seconds.
fn median_seconds(runs: usize, mut f: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[runs / 2]
}

fn paper_regime(runs: usize, omp_rows: bool, lasso_rows: bool) {
    if !omp_rows && !lasso_rows {
        return;
    }
    let n_problems = 20_000;
    let problems = PaperProblems::new(n_problems);
    let mean_l = problems.mean_samples();
    let PaperProblems { dictionary: dict, grids, atoms, signals, truths } = problems;
    let mut sampler = GridSampler::new();
    let omp = Omp::new(OmpParams { sparsity: 4, ..Default::default() }).unwrap();
    let mut work = Workspace::new();
    let mut code = SparseCode::new();

    let skip = |on: bool, f: &mut dyn FnMut()| {
        if on {
            median_seconds(runs, f)
        } else {
            f64::NAN
        }
    };
    let t_sample = skip(omp_rows, &mut || {
        for g in &grids {
            std::hint::black_box(sampler.sample(&dict, g).unwrap());
        }
    });
    let t_omp = skip(omp_rows, &mut || {
        for (d, y) in atoms.iter().zip(&signals) {
            omp.encode_into(d.as_view(), y, &mut work, &mut code).unwrap();
        }
    });
    let mut recovered = 0;
    let t_both = skip(omp_rows, &mut || {
        recovered = 0;
        for ((g, y), t) in grids.iter().zip(&signals).zip(&truths) {
            let d = sampler.sample(&dict, g).unwrap();
            omp.encode_into(d, y, &mut work, &mut code).unwrap();
            recovered += same_support(&code, t) as usize;
        }
    });
    // The same problems coded from the grid: the dictionary builds the normal equations in
    // its basis (from the grid's cosine moments) and never forms D(G).
    let mut recovered_grid = 0;
    let t_grid = skip(omp_rows, &mut || {
        recovered_grid = 0;
        for ((g, y), t) in grids.iter().zip(&signals).zip(&truths) {
            omp.encode_at(&dict, g, y, &mut work, &mut code).unwrap();
            recovered_grid += same_support(&code, t) as usize;
        }
    });
    let lasso =
        Lasso::new(LassoParams { lambda: 0.05, max_iterations: 200, tolerance: 1e-6, ..Default::default() })
            .unwrap();
    let t_lasso = skip(lasso_rows, &mut || {
        for (d, y) in atoms.iter().zip(&signals) {
            lasso.encode_into(d.as_view(), y, &mut work, &mut code).unwrap();
        }
    });
    // Flops: D(G) = Φ(G) A is 2lNM; OMP's norms and Dᵀy 4lM and one Gram column 2lM per atom.
    let (n, m) = (25.0, 25.0);
    let flops_sample = 2.0 * mean_l * n * m;
    let flops_omp = 4.0 * mean_l * m + 4.0 * 2.0 * mean_l * m;
    let rate = |t: f64| n_problems as f64 / t;
    println!("## Paper regime: {n_problems} problems, l in 60..200 (mean {mean_l:.1}), N = M = 25, L = 4, one thread");
    println!("| kernel | median s | problems/s | GFLOP/s |");
    println!("|---|---:|---:|---:|");
    println!(
        "| sample D(G) = Φ(G)A | {t_sample:.4} | {:.0} | {:.1} |",
        rate(t_sample),
        rate(t_sample) * flops_sample * 1e-9
    );
    println!("| OMP, D(G) given | {t_omp:.4} | {:.0} | {:.1} |", rate(t_omp), rate(t_omp) * flops_omp * 1e-9);
    println!(
        "| sample + OMP | {t_both:.4} | {:.0} | {:.1} |",
        rate(t_both),
        rate(t_both) * (flops_sample + flops_omp) * 1e-9
    );
    println!("| OMP from the grid (`Pursuit::encode_at`) | {t_grid:.4} | {:.0} | - |", rate(t_grid));
    println!("| FISTA (λ 0.05, ≤ 200 it.), D(G) given | {t_lasso:.4} | {:.0} | - |", rate(t_lasso));
    println!(
        "support recovery: sample + OMP {:.2}%, from the grid {:.2}%\n",
        100.0 * recovered as f64 / n_problems as f64,
        100.0 * recovered_grid as f64 / n_problems as f64
    );
}

fn standard_regime(runs: usize, omp_rows: bool, lasso_rows: bool) {
    if !omp_rows && !lasso_rows {
        return;
    }
    let (count, sparsity) = (100_000, StandardProblems::SHAPE.2);
    let StandardProblems { atoms, signals, truths } = StandardProblems::new(count);
    let omp = Omp::new(OmpParams { sparsity, ..Default::default() }).unwrap();
    let mut codes = Vec::new();
    let skip = |on: bool, f: &mut dyn FnMut()| {
        if on {
            median_seconds(runs, f)
        } else {
            f64::NAN
        }
    };
    let t_omp = skip(omp_rows, &mut || codes = omp.encode_batch(&atoms, &signals).unwrap());
    let recovered = codes.iter().zip(&truths).filter(|(c, t)| same_support(c, t)).count();
    // The correlation stage alone, on this thread: the products `Dᵀ Y` batch OMP makes,
    // one block of signals at a time into one buffer.
    let (atoms_t, block) = (atoms.transpose(), 256);
    let mut correlations = DMatrix::<f64>::zeros(atoms.ncols(), block);
    let t_correlations = skip(omp_rows, &mut || {
        for start in (0..count).step_by(block) {
            let len = block.min(count - start);
            let mut out = correlations.columns_mut(0, len);
            out.gemm(1.0, &atoms_t, &signals.columns(start, len), 0.0);
        }
        std::hint::black_box(&correlations);
    });
    let correlation_flops = 2.0 * (atoms.nrows() * atoms.ncols() * count) as f64;
    let n_lasso = 5_000;
    let few = signals.columns(0, n_lasso).into_owned();
    let lasso =
        Lasso::new(LassoParams { lambda: 0.156, max_iterations: 200, tolerance: 0.0, ..Default::default() })
            .unwrap();
    let t_lasso = skip(lasso_rows, &mut || {
        std::hint::black_box(lasso.encode_batch(&atoms, &few).unwrap());
    });
    // To the exact solution: FISTA to a relative duality gap of 1e-6, and the homotopy.
    let exact = |algorithm, tolerance| {
        Lasso::new(LassoParams { lambda: 0.156, algorithm, max_iterations: 100_000, tolerance }).unwrap()
    };
    let (fista_exact, lars) = (exact(LassoAlgorithm::Fista, 1e-6), exact(LassoAlgorithm::Lars, 0.0));
    let (mut fista_codes, mut lars_codes) = (Vec::new(), Vec::new());
    let t_fista_exact =
        skip(lasso_rows, &mut || fista_codes = fista_exact.encode_batch(&atoms, &few).unwrap());
    let t_lars = skip(lasso_rows, &mut || lars_codes = lars.encode_batch(&atoms, &few).unwrap());
    let atoms_per_code =
        lars_codes.iter().map(|c| c.support.len()).sum::<usize>() as f64 / n_lasso.max(1) as f64;
    let objective =
        |code: &SparseCode<f64>, k: usize| lasso_objective(&atoms, few.column(k).as_slice(), code, 0.156);
    let worst_gap = (0..lars_codes.len().min(fista_codes.len()))
        .map(|k| {
            (objective(&fista_codes[k], k) - objective(&lars_codes[k], k)) / objective(&lars_codes[k], k)
        })
        .fold(f64::NEG_INFINITY, f64::max);
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    println!("## Standard size: n = 64, M = 256, fixed D, threads: {threads}");
    println!("| kernel | signals | median s | signals/s |");
    println!("|---|---:|---:|---:|");
    if omp_rows {
        println!("| batch OMP, L = 8 | {count} | {t_omp:.4} | {:.0} |", count as f64 / t_omp);
        println!(
            "| its correlations `DᵀY` alone, 256-signal blocks, one thread | {count} | {t_correlations:.4} | {:.0} ({:.1} GFLOP/s) |",
            count as f64 / t_correlations,
            correlation_flops / t_correlations * 1e-9
        );
    }
    if lasso_rows {
        println!(
            "| batch FISTA, λ = 0.156, 200 iterations | {n_lasso} | {t_lasso:.4} | {:.0} |",
            n_lasso as f64 / t_lasso
        );
        println!(
            "| batch FISTA to a duality gap of 1e-6, λ = 0.156 | {n_lasso} | {t_fista_exact:.4} | {:.0} |",
            n_lasso as f64 / t_fista_exact
        );
        println!(
            "| batch LARS (exact LASSO), λ = 0.156 | {n_lasso} | {t_lars:.4} | {:.0} |",
            n_lasso as f64 / t_lars
        );
    }
    if omp_rows {
        println!("support recovery (batch OMP): {:.2}%", 100.0 * recovered as f64 / count as f64);
    }
    if lasso_rows {
        println!("LARS: {atoms_per_code:.1} atoms per code; FISTA's objective above LARS's by at most {worst_gap:.1e} (relative)");
    }
}

fn main() {
    // Optional arguments pick sections: `paper`, `standard`, `lasso` (default: all).
    let args: Vec<String> = std::env::args().skip(1).collect();
    let wants = |s: &str| args.is_empty() || args.iter().any(|a| a == s);
    let runs = 9;
    paper_regime(runs, wants("paper"), wants("lasso"));
    standard_regime(runs, wants("standard"), wants("lasso"));
}
