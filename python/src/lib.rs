//! `cloud_dictionary._native`: the Python package's native half. NumPy `(n, 3)` float64
//! arrays in and out, the denoiser's parameters as keywords, the crate's errors as
//! `cloud_dictionary.Error` (a `ValueError`) with the crate's message, the GIL released
//! while the work runs. `cloud_dictionary/__init__.py` wraps it.
#![forbid(unsafe_code)]

use cloud_dictionary::nalgebra::Point3;
use cloud_dictionary::{
    DenoiseParams, Denoiser, DictionaryChoice, NoiseChoice, PointCloud, RadiusChoice, RelaxParams,
};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(_native, Error, PyValueError, "An error of cloud-dictionary: bad input or parameters.");

fn error(e: cloud_dictionary::Error) -> PyErr {
    Error::new_err(e.to_string())
}

/// The points of an `(n, 3)` array (any strides), checked for shape.
fn points_of(array: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<Point3<f64>>> {
    let view = array.as_array();
    if view.ncols() != 3 {
        return Err(Error::new_err(format!("points must have shape (n, 3), got {:?}", view.shape())));
    }
    Ok(view.rows().into_iter().map(|r| Point3::new(r[0], r[1], r[2])).collect())
}

/// An `(n, 3)` float64 array of `points`.
fn array_of<'py>(py: Python<'py>, points: &[Point3<f64>]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    // The shape matches the data: three values per point.
    Array2::from_shape_vec((points.len(), 3), flat)
        .map_or_else(|_| Array2::zeros((0, 3)).into_pyarray(py), |a| a.into_pyarray(py))
}

/// The denoiser's parameters from keywords (`None`: the default or automatic choice).
#[allow(clippy::too_many_arguments)]
fn params(
    radius: Option<f64>,
    points_per_patch: Option<usize>,
    noise: Option<f64>,
    dictionary: &str,
    passes: Option<usize>,
    refine_radius: Option<f64>,
    relax: bool,
    normals: bool,
    atoms: Option<usize>,
    training_patches: Option<usize>,
    learning_iterations: Option<usize>,
    seed: u64,
) -> PyResult<DenoiseParams> {
    let defaults = DenoiseParams::default();
    let dictionary = match dictionary {
        "learned" => DictionaryChoice::Learned,
        "axiomatic" => DictionaryChoice::Axiomatic,
        "plane" => DictionaryChoice::PlaneProjection,
        other => {
            return Err(Error::new_err(format!(
                "dictionary must be 'learned', 'axiomatic' or 'plane', got {other:?}"
            )))
        }
    };
    Ok(DenoiseParams {
        radius: match (radius, points_per_patch) {
            (Some(r), _) => RadiusChoice::Fixed(r),
            (None, Some(k)) => RadiusChoice::PointsPerPatch(k),
            (None, None) => defaults.radius,
        },
        noise: noise.map_or(NoiseChoice::Automatic, NoiseChoice::Fixed),
        dictionary,
        passes: passes.unwrap_or(defaults.passes),
        refine_radius: refine_radius.map_or(defaults.refine_radius, RadiusChoice::Fixed),
        tangential: relax.then(RelaxParams::default),
        normals,
        n_atoms: atoms.unwrap_or(defaults.n_atoms),
        training_patches: training_patches.unwrap_or(defaults.training_patches),
        learning_iterations: learning_iterations.unwrap_or(defaults.learning_iterations),
        seed,
        ..defaults
    })
}

/// Denoises an `(n, 3)` float64 array; returns a dict (`points`, `coverage`, `normals`,
/// `noise`, `radius`, `refine_radius`, `skipped_patches`, `mean_code_sizes`, `seconds`).
#[pyfunction]
#[pyo3(signature = (
    points, *, radius=None, points_per_patch=None, noise=None, dictionary="learned",
    passes=None, refine_radius=None, relax=true, normals=false, atoms=None,
    training_patches=None, learning_iterations=None, seed=0
))]
#[allow(clippy::too_many_arguments)]
fn denoise<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    radius: Option<f64>,
    points_per_patch: Option<usize>,
    noise: Option<f64>,
    dictionary: &str,
    passes: Option<usize>,
    refine_radius: Option<f64>,
    relax: bool,
    normals: bool,
    atoms: Option<usize>,
    training_patches: Option<usize>,
    learning_iterations: Option<usize>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let params = params(
        radius,
        points_per_patch,
        noise,
        dictionary,
        passes,
        refine_radius,
        relax,
        normals,
        atoms,
        training_patches,
        learning_iterations,
        seed,
    )?;
    let denoiser = Denoiser::new(params).map_err(error)?;
    let points = points_of(&points)?;
    let report = py
        .allow_threads(move || PointCloud::new(points).and_then(|cloud| denoiser.denoise(&cloud)))
        .map_err(error)?;
    let out = PyDict::new(py);
    out.set_item("points", array_of(py, &report.points))?;
    out.set_item("coverage", report.coverage.clone().into_pyarray(py))?;
    match &report.normals {
        Some(n) => {
            out.set_item("normals", array_of(py, &n.iter().map(|v| Point3::from(*v)).collect::<Vec<_>>()))?
        }
        None => out.set_item("normals", py.None())?,
    }
    out.set_item("noise", report.noise)?;
    out.set_item("radius", report.radius)?;
    out.set_item("refine_radius", report.refine_radius)?;
    out.set_item("skipped_patches", report.skipped_patches)?;
    out.set_item("mean_code_sizes", report.mean_code_sizes.clone())?;
    out.set_item("seconds", report.timings.total.as_secs_f64())?;
    Ok(out)
}

/// The noise level the automatic run would use on an `(n, 3)` float64 array.
#[pyfunction]
fn estimated_noise(py: Python<'_>, points: PyReadonlyArray2<'_, f64>) -> PyResult<f64> {
    let points = points_of(&points)?;
    py.allow_threads(move || {
        PointCloud::new(points).and_then(|cloud| Denoiser::default().estimated_noise(&cloud))
    })
    .map_err(error)
}

/// The threads the work uses; `threads(n)` sets them once, before any work (0: one per core).
#[pyfunction]
#[pyo3(signature = (count=None))]
fn threads(count: Option<usize>) -> PyResult<usize> {
    if let Some(n) = count {
        rayon_pool(n)?;
    }
    Ok(cloud_dictionary_threads())
}

fn rayon_pool(n: usize) -> PyResult<()> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .map_err(|e| Error::new_err(format!("threads({n}): {e} (set it once, before any work)")))
}

fn cloud_dictionary_threads() -> usize {
    rayon::current_num_threads()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(denoise, m)?)?;
    m.add_function(wrap_pyfunction!(estimated_noise, m)?)?;
    m.add_function(wrap_pyfunction!(threads, m)?)?;
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
