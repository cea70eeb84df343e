"""Type stubs of the native module (see ``cloud_dictionary``)."""

from typing import Any, Dict, Optional

import numpy as np

__version__: str

class Error(ValueError): ...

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
    atoms: Optional[int] = ...,
    training_patches: Optional[int] = ...,
    learning_iterations: Optional[int] = ...,
    seed: int = ...,
) -> Dict[str, Any]: ...
def estimated_noise(points: np.ndarray) -> float: ...
def threads(count: Optional[int] = ...) -> int: ...
