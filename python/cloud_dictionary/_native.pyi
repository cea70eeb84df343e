"""Type stubs of the native module (see ``cloud_dictionary``)."""

from typing import Any, Dict, Optional, Tuple

import numpy as np

__version__: str

class Error(ValueError): ...

class Dictionary:
    def __init__(self, family: str, size: int, coefficients: np.ndarray) -> None: ...
    @staticmethod
    def axiomatic(family: str = ..., size: int = ..., atoms: Optional[int] = ...) -> "Dictionary": ...
    @staticmethod
    def learn(
        points: np.ndarray,
        *,
        atoms: Optional[int] = ...,
        training_patches: Optional[int] = ...,
        learning_iterations: Optional[int] = ...,
        seed: int = ...,
    ) -> "Dictionary": ...
    @staticmethod
    def load(path: str) -> "Dictionary": ...
    def save(self, path: str) -> None: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> "Dictionary": ...
    @property
    def n_atoms(self) -> int: ...
    @property
    def coefficients(self) -> np.ndarray: ...
    def sample(self, grid: np.ndarray) -> np.ndarray: ...

def omp(
    atoms: np.ndarray, signal: np.ndarray, sparsity: int, residual_tolerance: float = ...
) -> Tuple[np.ndarray, np.ndarray, float]: ...
def lasso(
    atoms: np.ndarray,
    signal: np.ndarray,
    lam: float,
    algorithm: str = ...,
    max_iterations: int = ...,
    tolerance: float = ...,
) -> Tuple[np.ndarray, np.ndarray, float]: ...

def denoise(
    points: np.ndarray,
    *,
    radius: Optional[float] = ...,
    points_per_patch: Optional[int] = ...,
    noise: Optional[float] = ...,
    dictionary: str = ...,
    passes: Optional[int] = ...,
    refine_radius: Optional[float] = ...,
    relax: bool = ...,
    normals: bool = ...,
    outliers: bool = ...,
    atoms: Optional[int] = ...,
    training_patches: Optional[int] = ...,
    learning_iterations: Optional[int] = ...,
    seed: int = ...,
) -> Dict[str, Any]: ...
def estimated_noise(points: np.ndarray) -> float: ...
def threads(count: Optional[int] = ...) -> int: ...
