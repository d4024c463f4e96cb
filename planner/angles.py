"""Angle wrapping, the one body every layer uses (rad).

Plain Python and numpy-free, so that the protocol layer can use it without loading
the compiled kernels; :data:`planner.kinematics.wrap_angle_jit` is the same body
compiled, for kernels.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, overload

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

__all__ = ["wrap_angle"]

_TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(a: float) -> float: ...


@overload
def wrap_angle(a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...


def wrap_angle(a: float | npt.NDArray[np.float64]) -> float | npt.NDArray[np.float64]:
    """The angle ``a`` (rad; a float, or a float64 array element-wise) wrapped into
    ``[-pi, pi)``."""
    return (a + math.pi) % _TWO_PI - math.pi
