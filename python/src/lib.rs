//! `cloud_dictionary._native`: the Python package's native half. NumPy `(n, 3)` float64
//! arrays in and out, the denoiser's parameters as keywords, the crate's errors as
//! `cloud_dictionary.Error` (a `ValueError`) with the crate's message, the GIL released
//! while the work runs. `cloud_dictionary/__init__.py` wraps it.
#![forbid(unsafe_code)]

use cloud_dictionary::denoise::Timings;
use cloud_dictionary::nalgebra::{DMatrix, Point2, Point3};
use cloud_dictionary::{
    AnyBasis, BasisDescriptor, BasisDictionary, CentreStrategy, ContinuousDictionary, DenoiseParams,
    Denoiser, DictionaryChoice, Lasso, LassoAlgorithm, LassoParams, NoiseChoice, Omp, OmpParams, PointCloud,
    Pursuit, RadiusChoice, RelaxParams, SparseCode, StageHistory, TileOutcome,
};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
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

/// The denoiser of some parameters, made and checked once from keywords ([`params`]) and
/// handed to the work.
#[pyclass(module = "cloud_dictionary._native", frozen)]
struct Params {
    denoiser: Denoiser,
}

/// The denoiser's parameters from keywords; `None` keeps the default or automatic choice.
#[pyfunction]
#[pyo3(signature = (
    *, radius=None, points_per_patch=None, noise=None, dictionary="learned",
    passes=None, refine_radius=None, relax=true, normals=false, outliers=true, atoms=None,
    training_patches=None, learning_iterations=None, seed=0, one_sheet=true, patches_per_point=None,
    refine_patches_per_point=None
))]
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
    outliers: bool,
    atoms: Option<usize>,
    training_patches: Option<usize>,
    learning_iterations: Option<usize>,
    seed: u64,
    one_sheet: bool,
    patches_per_point: Option<usize>,
    refine_patches_per_point: Option<usize>,
) -> PyResult<Params> {
    // The keywords; `None` keeps the default or automatic choice.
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
    let params = DenoiseParams {
        radius: match (radius, points_per_patch) {
            (Some(_), Some(_)) => {
                return Err(Error::new_err("give radius or points_per_patch, not both"));
            }
            (Some(r), None) => RadiusChoice::Fixed(r),
            (None, Some(k)) => RadiusChoice::PointsPerPatch(k),
            (None, None) => defaults.radius,
        },
        noise: noise.map_or(NoiseChoice::Automatic, NoiseChoice::Fixed),
        dictionary,
        passes: passes.unwrap_or(defaults.passes),
        refine_radius: refine_radius.map_or(defaults.refine_radius, RadiusChoice::Fixed),
        tangential: relax.then(RelaxParams::default),
        normals,
        outliers,
        n_atoms: atoms.unwrap_or(defaults.n_atoms),
        training_patches: training_patches.unwrap_or(defaults.training_patches),
        learning_iterations: learning_iterations.unwrap_or(defaults.learning_iterations),
        seed,
        one_sheet,
        centres: patches_per_point.map_or(defaults.centres, |n| CentreStrategy::per_point(n, seed)),
        refine_centres: refine_patches_per_point
            .map_or(defaults.refine_centres, |n| CentreStrategy::per_point(n, seed)),
        ..defaults
    };
    // Checked here, so that a bad keyword fails before any work.
    Ok(Params { denoiser: Denoiser::new(params).map_err(error)? })
}

/// Denoises an `(n, 3)` float64 array; returns a dict (`points`, `coverage`, `normals`,
/// `outliers`, `noise`, `radius`, `refine_radius`, `skipped_patches`, `mean_code_sizes`,
/// `seconds`, `stage_seconds`).
#[pyfunction]
fn denoise<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    params: &Params,
) -> PyResult<Bound<'py, PyDict>> {
    let denoiser = params.denoiser.clone();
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
    match &report.outliers {
        Some(flags) => out.set_item("outliers", flags.clone().into_pyarray(py))?,
        None => out.set_item("outliers", py.None())?,
    }
    out.set_item("noise", report.noise)?;
    out.set_item("radius", report.radius)?;
    out.set_item("refine_radius", report.refine_radius)?;
    out.set_item("skipped_patches", report.skipped_patches)?;
    out.set_item("mean_code_sizes", report.mean_code_sizes.clone())?;
    out.set_item("seconds", report.timings.total.as_secs_f64())?;
    out.set_item("stage_seconds", stage_seconds(py, &report.timings)?)?;
    Ok(out)
}

/// The stages of `t` by name, in seconds.
fn stage_seconds<'py>(py: Python<'py>, t: &Timings) -> PyResult<Bound<'py, PyDict>> {
    let stages = PyDict::new(py);
    for (name, d) in [
        ("estimate", t.estimate),
        ("learn", t.learn),
        ("extract", t.extract),
        ("code", t.code),
        ("average", t.average),
        ("relax", t.relax),
        ("outliers", t.outliers),
    ] {
        stages.set_item(name, d.as_secs_f64())?;
    }
    Ok(stages)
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

/// The thread count set by `threads(n)`.
static CHOSEN_THREADS: std::sync::OnceLock<usize> = std::sync::OnceLock::new();

/// The threads the work uses; `threads(n)` sets them once, before any work (0: one per
/// core). Asking does not fix them: the pool is made by the first work or by `threads(n)`.
#[pyfunction]
#[pyo3(signature = (count=None))]
fn threads(count: Option<usize>) -> PyResult<usize> {
    if let Some(n) = count {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::new_err(format!("threads({n}): {e} (set it once, before any work)")))?;
        let _ = CHOSEN_THREADS.set(rayon::current_num_threads());
    }
    // Before the pool exists, what it will have: RAYON_NUM_THREADS, else one per core.
    Ok(CHOSEN_THREADS.get().copied().unwrap_or_else(|| {
        std::env::var("RAYON_NUM_THREADS")
            .ok()
            .and_then(|v| v.parse().ok())
            .filter(|&n: &usize| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }))
}

/// A matrix of a NumPy 2-D array (any strides).
fn matrix_of(array: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let view = array.as_array();
    DMatrix::from_fn(view.nrows(), view.ncols(), |i, j| view[(i, j)])
}

/// A NumPy 2-D array of a matrix.
fn array_of_matrix<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// A sparse code as `(support, values, residual_norm)`.
type Code<'py> = (Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<f64>>, f64);

fn code_of<'py>(py: Python<'py>, code: SparseCode<f64>) -> Code<'py> {
    (code.support.into_pyarray(py), code.values.into_pyarray(py), code.residual_norm)
}

/// A continuous dictionary: atoms `d_m(u) = Σ_i φ_i(u) A_im` over a basis family on the
/// unit disk (the crate's `BasisDictionary`).
#[pyclass(module = "cloud_dictionary._native", frozen)]
struct Dictionary {
    inner: BasisDictionary<f64, AnyBasis>,
}

fn basis_of(family: &str, size: usize) -> PyResult<AnyBasis> {
    let descriptor = match family {
        "cosine" => BasisDescriptor::Cosine { order: size },
        "legendre" => BasisDescriptor::Legendre { order: size },
        "zernike" => BasisDescriptor::Zernike { n_functions: size },
        other => {
            return Err(Error::new_err(format!(
                "basis must be 'cosine', 'legendre' or 'zernike', got {other:?}"
            )))
        }
    };
    AnyBasis::new(descriptor).map_err(error)
}

#[pymethods]
impl Dictionary {
    /// The dictionary of `coefficients` (`N × M`, `N` the family's functions) over
    /// the basis `family` of `size` (`cosine`/`legendre`: order `K`, `K²` functions;
    /// `zernike`: `N` functions).
    #[new]
    #[pyo3(signature = (family, size, coefficients))]
    fn new(family: &str, size: usize, coefficients: PyReadonlyArray2<'_, f64>) -> PyResult<Self> {
        let inner = BasisDictionary::new(basis_of(family, size)?, matrix_of(&coefficients)).map_err(error)?;
        Ok(Self { inner })
    }

    /// The basis functions themselves as `atoms` atoms (the axiomatic dictionary).
    #[staticmethod]
    #[pyo3(signature = (family="cosine", size=5, atoms=None))]
    fn axiomatic(family: &str, size: usize, atoms: Option<usize>) -> PyResult<Self> {
        let basis = basis_of(family, size)?;
        let n = atoms.unwrap_or_else(|| cloud_dictionary::Basis::<f64>::n_functions(&basis));
        Ok(Self { inner: BasisDictionary::identity(basis, n).map_err(error)? })
    }

    /// The dictionary an automatic `denoise` would learn on `points` (`(n, 3)` float64).
    #[staticmethod]
    #[pyo3(signature = (points, *, atoms=None, training_patches=None, learning_iterations=None, seed=0))]
    fn learn(
        py: Python<'_>,
        points: PyReadonlyArray2<'_, f64>,
        atoms: Option<usize>,
        training_patches: Option<usize>,
        learning_iterations: Option<usize>,
        seed: u64,
    ) -> PyResult<Self> {
        let defaults = DenoiseParams::default();
        let params = DenoiseParams {
            n_atoms: atoms.unwrap_or(defaults.n_atoms),
            training_patches: training_patches.unwrap_or(defaults.training_patches),
            learning_iterations: learning_iterations.unwrap_or(defaults.learning_iterations),
            seed,
            ..defaults
        };
        let denoiser = Denoiser::new(params).map_err(error)?;
        let points = points_of(&points)?;
        let plan = py
            .allow_threads(move || PointCloud::new(points).and_then(|cloud| denoiser.plan(&cloud)))
            .map_err(error)?;
        let inner = plan.dictionary().cloned().ok_or_else(|| Error::new_err("the plan has no dictionary"))?;
        Ok(Self { inner })
    }

    /// A dictionary saved by `save` (or the crate's `BasisDictionary::save`).
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        Ok(Self { inner: BasisDictionary::load(&path).map_err(error)? })
    }

    /// Saves the dictionary as JSON (the file is replaced in one step).
    fn save(&self, path: std::path::PathBuf) -> PyResult<()> {
        self.inner.save(&path).map_err(error)
    }

    /// The dictionary as a JSON document.
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// A dictionary from a JSON document.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(Self { inner: BasisDictionary::from_json(text).map_err(error)? })
    }

    /// The number of atoms `M`.
    #[getter]
    fn n_atoms(&self) -> usize {
        self.inner.n_atoms()
    }

    /// The coefficients `A` (`N × M`).
    #[getter]
    fn coefficients<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        array_of_matrix(py, self.inner.coefficients())
    }

    /// `D(G)`: the atoms at the points `grid` (`(l, 2)`, in the unit disk), `(l, M)`.
    fn sample<'py>(
        &self,
        py: Python<'py>,
        grid: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let view = grid.as_array();
        if view.ncols() != 2 {
            return Err(Error::new_err(format!("grid must have shape (l, 2), got {:?}", view.shape())));
        }
        let grid: Vec<Point2<f64>> = view.rows().into_iter().map(|r| Point2::new(r[0], r[1])).collect();
        Ok(array_of_matrix(py, &self.inner.sample(&grid).map_err(error)?))
    }

    fn __repr__(&self) -> String {
        format!(
            "Dictionary({:?}, {} atoms)",
            cloud_dictionary::KnownBasis::descriptor(self.inner.basis()),
            self.inner.n_atoms()
        )
    }
}

/// OMP: at most `sparsity` atoms of `atoms` (`(l, M)`) for `signal` (`l`), stopping early
/// once `‖r‖² ≤ l · residual_tolerance`. Returns `(support, values, residual_norm)`.
#[pyfunction]
#[pyo3(signature = (atoms, signal, sparsity, residual_tolerance=0.0))]
fn omp<'py>(
    py: Python<'py>,
    atoms: PyReadonlyArray2<'py, f64>,
    signal: PyReadonlyArray1<'py, f64>,
    sparsity: usize,
    residual_tolerance: f64,
) -> PyResult<Code<'py>> {
    let solver = Omp::new(OmpParams { sparsity, residual_tolerance, ..Default::default() }).map_err(error)?;
    let (d, y) = (matrix_of(&atoms), signal.as_array().to_vec());
    let code = py.allow_threads(move || solver.encode(&d, &y.into())).map_err(error)?;
    Ok(code_of(py, code))
}

/// LASSO, `½‖y − D z‖² + λ‖z‖₁`, on `atoms` (`(l, M)`) for `signal` (`l`): exactly by
/// the homotopy (`algorithm="lars"`, the default) or by `"fista"`/`"ista"` to a relative
/// duality gap of `tolerance`. Returns `(support, values, residual_norm)`.
#[pyfunction]
#[pyo3(signature = (atoms, signal, lam, algorithm="lars", max_iterations=1000, tolerance=1e-6))]
fn lasso<'py>(
    py: Python<'py>,
    atoms: PyReadonlyArray2<'py, f64>,
    signal: PyReadonlyArray1<'py, f64>,
    lam: f64,
    algorithm: &str,
    max_iterations: usize,
    tolerance: f64,
) -> PyResult<Code<'py>> {
    let algorithm = match algorithm {
        "lars" => LassoAlgorithm::Lars,
        "fista" => LassoAlgorithm::Fista,
        "ista" => LassoAlgorithm::Ista,
        other => {
            return Err(Error::new_err(format!("algorithm must be 'lars', 'fista' or 'ista', got {other:?}")))
        }
    };
    let solver =
        Lasso::new(LassoParams { lambda: lam, algorithm, max_iterations, tolerance }).map_err(error)?;
    let (d, y) = (matrix_of(&atoms), signal.as_array().to_vec());
    let code = py.allow_threads(move || solver.encode(&d, &y.into())).map_err(error)?;
    Ok(code_of(py, code))
}

/// An out-of-core run in steps (the crate's `io::TileJob`): prepared once in a folder,
/// each tile of each stage run by any process that opens the folder, finished once.
#[pyclass(module = "cloud_dictionary._native", frozen)]
struct TileJob {
    inner: cloud_dictionary::io::TileJob,
}

/// A tile stage's outcome as a dict of plain values (what a Dask task returns).
fn outcome_dict<'py>(py: Python<'py>, o: &TileOutcome) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("moved", o.moved)?;
    out.set_item("stepped", o.stepped)?;
    out.set_item("low", o.low.to_vec())?;
    out.set_item("high", o.high.to_vec())?;
    out.set_item("coded", o.coded)?;
    out.set_item("atoms", o.atoms)?;
    out.set_item("skipped", o.skipped)?;
    out.set_item("loaded", o.loaded)?;
    out.set_item("largest_load", o.largest_load)?;
    out.set_item("patches", o.patches)?;
    out.set_item("halo_growths", o.halo_growths)?;
    out.set_item("seconds", o.timings.total.as_secs_f64())?;
    out.set_item("stage_seconds", stage_seconds(py, &o.timings)?)?;
    Ok(out)
}

/// A duration of `seconds` (finite, `>= 0`).
fn duration(seconds: f64) -> PyResult<std::time::Duration> {
    std::time::Duration::try_from_secs_f64(seconds)
        .map_err(|_| Error::new_err(format!("seconds must be finite and >= 0, got {seconds}")))
}

/// The outcome an [`outcome_dict`] holds.
fn outcome_of(d: &Bound<'_, PyDict>) -> PyResult<TileOutcome> {
    fn item<'py, T: FromPyObject<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
        let value = d.get_item(key)?.ok_or_else(|| Error::new_err(format!("tile outcome lacks {key:?}")))?;
        value.extract().map_err(|e| Error::new_err(format!("tile outcome {key:?}: {e}")))
    }
    let mut o = TileOutcome::default();
    o.moved = item(d, "moved")?;
    o.stepped = item(d, "stepped")?;
    o.low = item(d, "low")?;
    o.high = item(d, "high")?;
    o.coded = item(d, "coded")?;
    o.atoms = item(d, "atoms")?;
    o.skipped = item(d, "skipped")?;
    o.loaded = item(d, "loaded")?;
    o.largest_load = item(d, "largest_load")?;
    o.patches = item(d, "patches")?;
    o.halo_growths = item(d, "halo_growths")?;
    o.timings.total = duration(item(d, "seconds")?)?;
    let stages: Bound<'_, PyDict> = item(d, "stage_seconds")?;
    let t = &mut o.timings;
    for (name, slot) in [
        ("extract", &mut t.extract),
        ("code", &mut t.code),
        ("average", &mut t.average),
        ("relax", &mut t.relax),
    ] {
        *slot = duration(item(&stages, name)?)?;
    }
    Ok(o)
}

/// The history a list (stages) of lists (tiles) of outcome dicts holds.
fn history_of(stages: Vec<Vec<Bound<'_, PyDict>>>) -> PyResult<StageHistory> {
    let mut history = StageHistory::new();
    for stage in stages {
        history.push(stage.iter().map(outcome_of).collect::<PyResult<_>>()?);
    }
    Ok(history)
}

#[pymethods]
impl TileJob {
    /// Buckets the point file `input` (XYZ or binary PLY) into tiles of about
    /// `points_per_tile` points (`None`: chosen from the plan) in the empty (or new)
    /// folder `folder` and measures the plan, with every thread of this process.
    #[staticmethod]
    #[pyo3(signature = (input, folder, points_per_tile, params))]
    fn prepare(
        py: Python<'_>,
        input: std::path::PathBuf,
        folder: std::path::PathBuf,
        points_per_tile: Option<usize>,
        params: &Params,
    ) -> PyResult<Self> {
        let denoiser = params.denoiser.clone();
        let inner = py
            .allow_threads(move || {
                cloud_dictionary::io::TileJob::prepare(
                    &denoiser,
                    &input,
                    &folder,
                    points_per_tile,
                    &mut |_| std::ops::ControlFlow::Continue(()),
                )
            })
            .map_err(error)?;
        Ok(Self { inner })
    }

    /// The job prepared in `folder` with `params`.
    #[staticmethod]
    fn open(folder: std::path::PathBuf, params: &Params) -> PyResult<Self> {
        let inner = cloud_dictionary::io::TileJob::open(&params.denoiser, &folder).map_err(error)?;
        Ok(Self { inner })
    }

    #[getter]
    fn tiles(&self) -> usize {
        self.inner.tiles()
    }

    #[getter]
    fn points_per_tile(&self) -> usize {
        self.inner.points_per_tile()
    }

    #[getter]
    fn predicted_overhead(&self) -> f64 {
        self.inner.predicted_overhead()
    }

    #[getter]
    fn stages(&self) -> usize {
        self.inner.stages()
    }

    #[getter]
    fn points(&self) -> usize {
        self.inner.points()
    }

    #[getter]
    fn tile_points(&self) -> Vec<usize> {
        self.inner.tile_points().to_vec()
    }

    #[getter]
    fn noise(&self) -> f64 {
        self.inner.plan().noise()
    }

    #[getter]
    fn radius(&self) -> f64 {
        self.inner.plan().radius()
    }

    #[getter]
    fn refine_radius(&self) -> Option<f64> {
        self.inner.plan().refine_radius()
    }

    /// Runs `tile` of `stage` given the outcomes of every earlier stage; returns its
    /// outcome.
    fn run_tile<'py>(
        &self,
        py: Python<'py>,
        stage: usize,
        tile: usize,
        history: Vec<Vec<Bound<'py, PyDict>>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let history = history_of(history)?;
        let outcome = py.allow_threads(|| self.inner.run_tile(stage, tile, &history)).map_err(error)?;
        outcome_dict(py, &outcome)
    }

    /// Removes the files no stage after `done` reads.
    fn prune(&self, done: usize) -> PyResult<()> {
        self.inner.prune(done).map_err(error)
    }

    /// Writes the output file (the input's format) once `history` holds every stage;
    /// returns the run's report as a dict.
    fn finish<'py>(
        &self,
        py: Python<'py>,
        output: std::path::PathBuf,
        history: Vec<Vec<Bound<'py, PyDict>>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let history = history_of(history)?;
        let report = py.allow_threads(|| self.inner.finish(&output, &history)).map_err(error)?;
        let out = PyDict::new(py);
        out.set_item("points", report.points)?;
        out.set_item("tiles", report.tiles)?;
        out.set_item("points_per_tile", report.points_per_tile)?;
        out.set_item("predicted_overhead", report.predicted_overhead)?;
        out.set_item("noise", report.noise)?;
        out.set_item("radius", report.radius)?;
        out.set_item("refine_radius", report.refine_radius)?;
        out.set_item("skipped_patches", report.skipped_patches)?;
        out.set_item("mean_code_sizes", report.mean_code_sizes.clone())?;
        out.set_item("left_in_place", report.left_in_place)?;
        out.set_item("halo_growths", report.halo_growths)?;
        out.set_item("largest_load", report.largest_load)?;
        out.set_item("load_factor", report.load_factor)?;
        out.set_item("patch_factor", report.patch_factor)?;
        out.set_item("seconds", report.timings.total.as_secs_f64())?;
        out.set_item("stage_seconds", stage_seconds(py, &report.timings)?)?;
        Ok(out)
    }
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Dictionary>()?;
    m.add_class::<Params>()?;
    m.add_class::<TileJob>()?;
    m.add_function(wrap_pyfunction!(params, m)?)?;
    m.add_function(wrap_pyfunction!(omp, m)?)?;
    m.add_function(wrap_pyfunction!(lasso, m)?)?;
    m.add_function(wrap_pyfunction!(denoise, m)?)?;
    m.add_function(wrap_pyfunction!(estimated_noise, m)?)?;
    m.add_function(wrap_pyfunction!(threads, m)?)?;
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
