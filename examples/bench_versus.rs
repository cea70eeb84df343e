//! The crate's side of the side-by-side kernel benchmark against SPAMS
//! (`benches/versus_spams.py` drives it): `export DIR` writes the problems of
//! `bench_kernels` as raw little-endian `f64` files, `run DIR KERNEL` times one run of a
//! kernel on them and prints one JSON line, so both libraries code identical inputs in
//! alternating rounds.
//!
//! ```sh
//! cargo build --release --example bench_versus
//! target/release/examples/bench_versus export /tmp/versus
//! RAYON_NUM_THREADS=1 target/release/examples/bench_versus run /tmp/versus omp
//! ```
//!
//! Kernels: `omp` (batch OMP, standard size, L = 8), `fista` (200 FISTA iterations,
//! λ = 0.156, the first 5,000 signals), `lars` (the exact LASSO, same signals), `paper-omp`
//! (OMP with each problem's `D(G)` given, L = 4), `paper-sample-omp` (the crate samples
//! `D(G)` from the continuous dictionary, then OMP), `paper-grid-omp` (the crate codes
//! each problem from its grid, `Pursuit::encode_at`, without forming `D(G)`).

#[path = "support/problems.rs"]
mod problems;
use cloud_dictionary::{
    GridSampler, Lasso, LassoAlgorithm, LassoParams, Omp, OmpParams, Pursuit, SparseCode, Workspace,
};
use nalgebra::{DMatrix, DMatrixView};
use problems::{lasso_objective, PaperProblems, StandardProblems};
use std::path::Path;
use std::time::Instant;

/// Standard-size signals, and how many of them the LASSO kernels code.
const STANDARD_SIGNALS: usize = 100_000;
const LASSO_SIGNALS: usize = 5_000;
/// Paper-regime problems.
const PAPER_PROBLEMS: usize = 20_000;
/// The LASSO's λ on the standard problems.
const LAMBDA: f64 = 0.156;

type Failure = Box<dyn std::error::Error>;

fn write_f64(path: &Path, values: impl IntoIterator<Item = f64>) -> Result<(), Failure> {
    let bytes: Vec<u8> = values.into_iter().flat_map(f64::to_le_bytes).collect();
    std::fs::write(path, bytes).map_err(|e| format!("{}: {e}", path.display()).into())
}

fn read_f64(path: &Path) -> Result<Vec<f64>, Failure> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() % 8 != 0 {
        return Err(format!("{}: not a whole number of f64 values", path.display()).into());
    }
    Ok(bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
}

/// Writes both regimes' problems: the standard atoms (`64 x 256`) and signals
/// (`64 x 100,000`), column-major; the paper problems' lengths, their `D(G)` (each
/// `l x 25`, column-major, one after the other) and signals; `meta.json` with the shapes.
fn export(dir: &Path) -> Result<(), Failure> {
    std::fs::create_dir_all(dir)?;
    let standard = StandardProblems::new(STANDARD_SIGNALS);
    write_f64(&dir.join("standard_atoms.f64"), standard.atoms.iter().copied())?;
    write_f64(&dir.join("standard_signals.f64"), standard.signals.iter().copied())?;
    let paper = PaperProblems::new(PAPER_PROBLEMS);
    write_f64(&dir.join("paper_lengths.f64"), paper.grids.iter().map(|g| g.len() as f64))?;
    write_f64(&dir.join("paper_atoms.f64"), paper.atoms.iter().flat_map(|d| d.iter().copied()))?;
    write_f64(&dir.join("paper_signals.f64"), paper.signals.iter().flatten().copied())?;
    let (n, m, sparsity) = StandardProblems::SHAPE;
    let meta = format!(
        "{{\"standard\": {{\"samples\": {n}, \"atoms\": {m}, \"signals\": {STANDARD_SIGNALS}, \"sparsity\": {sparsity}, \
         \"lasso_signals\": {LASSO_SIGNALS}, \"lambda\": {LAMBDA}}}, \
         \"paper\": {{\"problems\": {PAPER_PROBLEMS}, \"atoms\": 25, \"sparsity\": 4}}}}\n"
    );
    std::fs::write(dir.join("meta.json"), meta)?;
    Ok(())
}

/// Times one run of `kernel` on the exported problems; writes what the script compares
/// (OMP supports, LASSO objectives) next to them.
fn run(dir: &Path, kernel: &str) -> Result<(), Failure> {
    let (n, m, _) = StandardProblems::SHAPE;
    let (count, seconds) = match kernel {
        "omp" | "fista" | "lars" => {
            let atoms = DMatrix::from_vec(n, m, read_f64(&dir.join("standard_atoms.f64"))?);
            let signals = read_f64(&dir.join("standard_signals.f64"))?;
            let count = if kernel == "omp" { STANDARD_SIGNALS } else { LASSO_SIGNALS };
            let signals = DMatrix::from_column_slice(n, count, &signals[..n * count]);
            let pursuit: Box<dyn Pursuit<f64>> = match kernel {
                "omp" => Box::new(Omp::new(OmpParams { sparsity: 8, ..Default::default() })?),
                "fista" => Box::new(Lasso::new(LassoParams {
                    lambda: LAMBDA,
                    max_iterations: 200,
                    tolerance: 0.0,
                    ..Default::default()
                })?),
                _ => Box::new(Lasso::new(LassoParams {
                    lambda: LAMBDA,
                    algorithm: LassoAlgorithm::Lars,
                    ..Default::default()
                })?),
            };
            let start = Instant::now();
            let codes = pursuit.encode_batch(&atoms, &signals)?;
            let seconds = start.elapsed().as_secs_f64();
            match kernel {
                "omp" => write_f64(&dir.join("omp_supports.f64"), padded_supports(&codes, 8))?,
                _ => write_f64(
                    &dir.join(format!("{kernel}_objectives.f64")),
                    codes
                        .iter()
                        .enumerate()
                        .map(|(k, c)| lasso_objective(&atoms, signals.column(k).as_slice(), c, LAMBDA)),
                )?,
            }
            (count, seconds)
        }
        "paper-omp" | "paper-sample-omp" | "paper-grid-omp" => {
            let lengths: Vec<usize> =
                read_f64(&dir.join("paper_lengths.f64"))?.iter().map(|&l| l as usize).collect();
            let (all_atoms, all_signals) =
                (read_f64(&dir.join("paper_atoms.f64"))?, read_f64(&dir.join("paper_signals.f64"))?);
            let total: usize = lengths.iter().sum();
            if all_atoms.len() != total * 25 || all_signals.len() != total {
                return Err("paper problems: files do not match their lengths".into());
            }
            let omp = Omp::new(OmpParams { sparsity: 4, ..Default::default() })?;
            let (mut work, mut code) = (Workspace::new(), SparseCode::new());
            let mut codes = Vec::with_capacity(lengths.len());
            let seconds = if kernel == "paper-omp" {
                let start = Instant::now();
                let (mut a, mut s) = (0, 0);
                for &l in &lengths {
                    let d = DMatrixView::from_slice(&all_atoms[a..a + l * 25], l, 25);
                    omp.encode_into(d, &all_signals[s..s + l], &mut work, &mut code)?;
                    codes.push(code.clone());
                    (a, s) = (a + l * 25, s + l);
                }
                start.elapsed().as_secs_f64()
            } else {
                // The grids come from the same seeded generator as the exported `D(G)`;
                // the crate samples `D(G)` or codes from the grid without it.
                let paper = PaperProblems::new(PAPER_PROBLEMS);
                let from_grid = kernel == "paper-grid-omp";
                let mut sampler = GridSampler::new();
                let start = Instant::now();
                let mut s = 0;
                for (g, &l) in paper.grids.iter().zip(&lengths) {
                    let y = &all_signals[s..s + l];
                    if from_grid {
                        omp.encode_at(&paper.dictionary, g, y, &mut work, &mut code)?;
                    } else {
                        omp.encode_into(sampler.sample(&paper.dictionary, g)?, y, &mut work, &mut code)?;
                    }
                    codes.push(code.clone());
                    s += l;
                }
                start.elapsed().as_secs_f64()
            };
            write_f64(&dir.join(format!("{kernel}_supports.f64")), padded_supports(&codes, 4))?;
            (lengths.len(), seconds)
        }
        other => return Err(format!("unknown kernel `{other}`").into()),
    };
    println!("{{\"kernel\": \"{kernel}\", \"count\": {count}, \"seconds\": {seconds}}}");
    Ok(())
}

/// Each code's support, sorted and padded with -1 to `width` entries.
fn padded_supports(codes: &[SparseCode<f64>], width: usize) -> Vec<f64> {
    codes
        .iter()
        .flat_map(|c| {
            let mut s: Vec<f64> = c.support.iter().map(|&a| a as f64).collect();
            s.sort_by(f64::total_cmp);
            s.resize(width, -1.0);
            s
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["export", dir] => export(Path::new(dir)),
        ["run", dir, kernel] => run(Path::new(dir), kernel),
        _ => Err("usage: bench_versus export DIR | bench_versus run DIR KERNEL".into()),
    };
    if let Err(e) = result {
        eprintln!("bench_versus: {e}");
        std::process::exit(1);
    }
}
