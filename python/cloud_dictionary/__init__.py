"""Denoise point clouds with sparse codes over continuous dictionaries.

NumPy arrays in and out: ``points`` is an ``(n, 3)`` float64 array (any strides)::

    import numpy as np
    import cloud_dictionary as cd

    noisy = np.loadtxt("scan.xyz")[:, :3]
    result = cd.denoise(noisy)
    print(result.noise, result.radius)
    np.savetxt("denoised.xyz", result.points)

Every keyword is a choice of the Rust crate's ``DenoiseParams``; ``None`` keeps its
automatic default. Errors of the crate (bad input or parameters) raise
:class:`Error`, a ``ValueError``, with the crate's message. The work runs with the GIL
released, on :func:`threads` threads, and gives the same result on any thread count.
"""

from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np

from . import _native

__all__ = [
    "PARAMETERS",
    "DenoiseReport",
    "Dictionary",
    "Error",
    "SparseCode",
    "TileJob",
    "denoise",
    "estimated_noise",
    "lasso",
    "omp",
    "threads",
    "__version__",
]

Error = _native.Error
Dictionary = _native.Dictionary
__version__ = _native.__version__


@dataclass(frozen=True)
class SparseCode:
    """A sparse code: ``values[k]`` weighs atom ``support[k]``."""

    support: np.ndarray
    """Atom indices, ascending."""
    values: np.ndarray
    """Their weights."""
    residual_norm: float
    """``‖y − D z‖``."""

    def dense(self, n_atoms: int) -> np.ndarray:
        """The code as a dense vector of ``n_atoms`` values."""
        z = np.zeros(n_atoms)
        z[self.support] = self.values
        return z


def omp(atoms: np.ndarray, signal: np.ndarray, sparsity: int, residual_tolerance: float = 0.0) -> SparseCode:
    """OMP on ``atoms`` (``(l, M)`` float64, e.g. ``Dictionary.sample(grid)``) for
    ``signal`` (``l`` values): at most ``sparsity`` atoms, stopping once
    ``‖r‖² ≤ l · residual_tolerance``."""
    return SparseCode(*_native.omp(atoms, signal, sparsity, residual_tolerance))


def lasso(
    atoms: np.ndarray,
    signal: np.ndarray,
    lam: float,
    algorithm: str = "lars",
    max_iterations: int = 1000,
    tolerance: float = 1e-6,
) -> SparseCode:
    """LASSO, ``½‖y − D z‖² + lam‖z‖₁``: exactly by the homotopy (``"lars"``) or by
    ``"fista"``/``"ista"`` to a relative duality gap of ``tolerance``."""
    return SparseCode(*_native.lasso(atoms, signal, lam, algorithm, max_iterations, tolerance))


@dataclass(frozen=True)
class DenoiseReport:
    """The result of :func:`denoise`."""

    points: np.ndarray
    """Denoised positions, ``(n, 3)`` float64, in input order."""
    coverage: np.ndarray
    """Patch estimates per point in the last pass (0: the point kept its position)."""
    normals: Optional[np.ndarray]
    """With ``normals=True``: unit normals ``(n, 3)``, consistently oriented."""
    outliers: Optional[np.ndarray]
    """With ``outliers=True`` (the default): per point, whether the input point lies more
    than six noise levels from the surface the outputs around it describe (a bool array;
    ``points[~outliers]`` drops them)."""
    noise: float
    """The noise level used (standard deviation, the cloud's units)."""
    radius: float
    """The first pass's patch radius."""
    refine_radius: Optional[float]
    """The later passes' patch radius (``None`` with one pass)."""
    skipped_patches: int
    """Degenerate patches skipped in the last pass."""
    mean_code_sizes: List[float]
    """Mean atoms per patch code, per pass."""
    seconds: float
    """Wall time of the run."""
    stage_seconds: Dict[str, float]
    """Wall time per stage: estimate, learn, extract, code, average, relax, outliers."""


def denoise(
    points: np.ndarray,
    *,
    radius: Optional[float] = None,
    points_per_patch: Optional[int] = None,
    noise: Optional[float] = None,
    dictionary: str = "learned",
    passes: Optional[int] = None,
    refine_radius: Optional[float] = None,
    relax: bool = True,
    normals: bool = False,
    outliers: bool = True,
    atoms: Optional[int] = None,
    training_patches: Optional[int] = None,
    learning_iterations: Optional[int] = None,
    seed: int = 0,
    one_sheet: bool = True,
    patches_per_point: Optional[int] = None,
    refine_patches_per_point: Optional[int] = None,
) -> DenoiseReport:
    """Denoises ``points``, an ``(n, 3)`` float64 array.

    radius: the first pass's patch radius (cloud units); default: sized for
        ``points_per_patch`` points (100).
    noise: the noise level; default: estimated from the cloud.
    dictionary: ``"learned"`` (on the cloud), ``"axiomatic"`` or ``"plane"``
        (PCA-plane projection).
    passes: coding passes (default 2); refine_radius: their radius after the first
        (default: cross-validated).
    relax: tangential relaxation after the last pass (``False``: points move only along
        their normals, so attributes stay with them).
    normals: also return consistently oriented normals.
    outliers: flag the points more than six noise levels off the surface (kept in
        ``points``).
    atoms, training_patches, learning_iterations: the learned dictionary's size and
        training; seed: every random choice.
    one_sheet: a patch keeps only the points of its centre's surface sheet, so thin
        parts and creases are not averaged across (``False``: every point of its ball).
    patches_per_point: about this many patches around each point in the first pass
        (default 100): where points are denser, only some of them (spread evenly, chosen
        by position) centre a patch, so the cost per point stops growing with the
        density; ``0``: a patch around every point.
    refine_patches_per_point: the same for the passes after the first, which make the
        output (default 100).

    Raises :class:`Error` for bad input (shape, NaN, too few points) or parameters,
    ``TypeError`` for an array that is not float64.
    """
    report = _native.denoise(points, _params(**_keywords(locals())))
    return DenoiseReport(**report)


def _keywords(scope: dict) -> dict:
    """The denoiser's keywords among a function's locals."""
    return {k: scope[k] for k in PARAMETERS}


PARAMETERS = (
    "radius",
    "points_per_patch",
    "noise",
    "dictionary",
    "passes",
    "refine_radius",
    "relax",
    "normals",
    "outliers",
    "atoms",
    "training_patches",
    "learning_iterations",
    "seed",
    "one_sheet",
    "patches_per_point",
    "refine_patches_per_point",
)
"""The keywords of :func:`denoise` that choose the denoiser's parameters (the ones a
:class:`TileJob` and :mod:`cloud_dictionary.dask` take too)."""


def _params(**keywords):
    """The native parameters of ``keywords`` (unknown names raise ``TypeError``)."""
    return _native.params(**keywords)


class TileJob:
    """An out-of-core run in steps that separate processes can run (the crate's
    ``io::TileJob``; :mod:`cloud_dictionary.dask` runs one task per step).

    ``TileJob.prepare(input, folder, points_per_tile, **params)`` buckets the point file
    ``input`` (XYZ or binary PLY) into tile files of about ``points_per_tile`` points
    (``None``: 500,000, or up to 2,000,000 where the plan predicts wide halos) in
    ``folder`` (new or empty) and
    measures the plan (noise, radii, dictionary) on a bounded sample, with every thread of
    this process. ``TileJob.open(folder, **params)`` opens it in any process that sees the
    folder (the same parameters: others are refused). Then :meth:`run_tile` for every tile
    of stage 1, 2, …, each given the outcomes of every earlier stage, and :meth:`finish`.
    Each step is pure: run again, it writes the same bytes. The output is the one-process
    out-of-core run's, bit for bit. The folder is not removed.
    """

    def __init__(self, native):
        self._native = native

    @staticmethod
    def prepare(input, folder, points_per_tile: Optional[int] = None, **params) -> "TileJob":
        """Prepares a job (see the class)."""
        return TileJob(_native.TileJob.prepare(str(input), str(folder), points_per_tile, _params(**params)))

    @staticmethod
    def open(folder, **params) -> "TileJob":
        """The job prepared in ``folder`` with ``params``."""
        return TileJob(_native.TileJob.open(str(folder), _params(**params)))

    @property
    def tiles(self) -> int:
        """Tiles holding points."""
        return self._native.tiles

    @property
    def stages(self) -> int:
        """Stages: one per pass, then the relaxation."""
        return self._native.stages

    @property
    def points(self) -> int:
        """The input's points."""
        return self._native.points

    @property
    def tile_points(self) -> List[int]:
        """Each tile's points."""
        return self._native.tile_points

    @property
    def points_per_tile(self) -> int:
        """The tile size the tiles were cut for (given, or chosen from the plan)."""
        return self._native.points_per_tile

    @property
    def predicted_overhead(self) -> float:
        """The halos' overhead in loaded points (per point and stage, minus one) the plan
        predicted for the tiles; the run measures it (``load_factor - 1``)."""
        return self._native.predicted_overhead

    @property
    def noise(self) -> float:
        """The noise level the plan fixed."""
        return self._native.noise

    @property
    def radius(self) -> float:
        """The first pass's patch radius."""
        return self._native.radius

    @property
    def refine_radius(self) -> Optional[float]:
        """The later passes' patch radius."""
        return self._native.refine_radius

    def run_tile(self, stage: int, tile: int, history: List[List[dict]]) -> dict:
        """Runs ``tile`` (from 0) of ``stage`` (from 1); ``history[s]`` holds the outcome
        dicts of stage ``s + 1``, one per tile. Returns this step's outcome: how far its
        points moved (``moved`` from the input, ``stepped`` from the stage before) and
        where to (``low``, ``high``), its codes (``coded``, ``atoms``), its loads
        (``loaded``, ``largest_load``, ``patches``, ``halo_growths``) and times
        (``seconds``, ``stage_seconds``)."""
        return self._native.run_tile(stage, tile, history)

    def prune(self, done: int) -> None:
        """Removes the files no stage after ``done`` reads (once all its tiles ran)."""
        self._native.prune(done)

    def finish(self, output, history: List[List[dict]]) -> dict:
        """Writes ``output`` (the input's format, everything else it holds kept) in the
        input's order; returns the report: ``points``, ``tiles``, ``noise``, ``radius``,
        ``refine_radius``, ``skipped_patches``, ``mean_code_sizes``, ``left_in_place``,
        ``halo_growths``, ``largest_load``, ``load_factor`` and ``patch_factor`` (points
        loaded and patches fitted over all tile stages, per point and stage: 1 + the
        halos' overhead), ``seconds`` (the steps' times added up), ``stage_seconds``."""
        return self._native.finish(str(output), history)


def estimated_noise(points: np.ndarray) -> float:
    """The noise level an automatic :func:`denoise` would use on ``points``."""
    return _native.estimated_noise(points)


def threads(count: Optional[int] = None) -> int:
    """The threads the work uses; ``threads(n)`` sets them, once, before any work
    (0: one per core). Results do not depend on it."""
    return _native.threads(count)
