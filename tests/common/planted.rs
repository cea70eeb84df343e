//! Planted sparse codes: the known answers of the pursuit and learner tests and benchmarks
//! (shared by `tests/`, `benches/pursuit.rs` and `examples/bench_kernels.rs`).

use cloud_dictionary::rng::Rng;

/// A random `sparsity`-sparse code over `n_atoms` atoms, from `rng`: distinct atoms,
/// magnitudes uniform in `[1, 2]`, random signs, as `(atom, value)` pairs.
pub fn planted_code(rng: &mut Rng, n_atoms: usize, sparsity: usize) -> Vec<(usize, f64)> {
    let mut atoms: Vec<usize> = (0..n_atoms).collect();
    rng.shuffle(&mut atoms);
    atoms
        .into_iter()
        .take(sparsity)
        .map(|a| {
            let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
            (a, sign * rng.uniform_in(1.0, 2.0))
        })
        .collect()
}
