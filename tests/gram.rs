//! Gram matrices of the basis families on the unit disk.

mod common;

use approx::assert_relative_eq;
use cloud_dictionary::{Basis, CosineBasis, DiskQuadrature, LegendreBasis, ZernikeBasis};
use nalgebra::DMatrix;

#[test]
fn gram_matrices_are_symmetric_positive_definite() {
    for name in common::FAMILIES {
        let w = common::family(name).gram();
        assert_eq!(w.shape(), (25, 25));
        assert_relative_eq!(w, w.transpose(), epsilon = 1e-14);
        let eigen = w.clone().symmetric_eigen();
        assert!(eigen.eigenvalues.min() > 1e-10, "{name}: {}", eigen.eigenvalues.min());
        assert!(w.clone().cholesky().is_some(), "{name}");
    }
}

#[test]
fn quadrature_is_converged_to_1e_10() {
    // The rule each family picks agrees with a much finer one.
    let families: Vec<Box<dyn Basis<f64>>> = vec![
        Box::new(CosineBasis::new(5).unwrap()),
        Box::new(CosineBasis::new(8).unwrap()),
        Box::new(CosineBasis::new(12).unwrap()),
        Box::new(LegendreBasis::new(8).unwrap()),
        Box::new(ZernikeBasis::new(66).unwrap()),
    ];
    for basis in &families {
        let chosen = basis.gram();
        let fine = DiskQuadrature::exact_for_degree(2 * basis.quadrature_degree() + 40).unwrap().gram(basis);
        let err = (&chosen - &fine).abs().max();
        assert!(err < 1e-10, "N = {}: {err:e}", basis.n_functions());
    }
}

#[test]
fn zernike_polynomials_are_orthonormal_on_the_disk() {
    let w = ZernikeBasis::new(45).unwrap().gram();
    assert_relative_eq!(w, DMatrix::<f64>::identity(45, 45), epsilon = 1e-12);
}

#[test]
fn closed_form_entries_of_the_tensor_families() {
    let pi = std::f64::consts::PI;
    // Cosines: phi_0 = 1, so W_00 = area = π; phi_(1,0) = cos(π(u+1)/2) = −sin(πu/2) is
    // odd in u, so W_01 = 0.
    let cos = CosineBasis::new(3).unwrap();
    let w = Basis::<f64>::gram(&cos);
    assert_relative_eq!(w[(0, 0)], pi, epsilon = 1e-13);
    assert_relative_eq!(w[(0, 1)], 0.0, epsilon = 1e-13);
    // Legendre: p_0(u) p_0(v) = 1/2, so W_00 = π/4; p_1(u) p_0(v) = (√3/2) u: W_11 = (3/4)(π/4).
    let leg = LegendreBasis::new(3).unwrap();
    let w = Basis::<f64>::gram(&leg);
    assert_relative_eq!(w[(0, 0)], pi / 4.0, epsilon = 1e-13);
    assert_relative_eq!(w[(1, 1)], 3.0 * pi / 16.0, epsilon = 1e-13);
    assert_relative_eq!(w[(1, 2)], 0.0, epsilon = 1e-13);
}
