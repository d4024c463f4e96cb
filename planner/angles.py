"""Angle wrapping, the one module every layer takes it from (rad).

Two wraps, for two needs: :func:`wrap_angle` into [-pi, pi), the body the planner and the
simulator step with (:data:`planner.kinematics.wrap_angle_jit` is the same body compiled, for
kernels), and :func:`wrap_angle_closed` into [-pi, pi] by an exact remainder, for headings on
the wire (VDA 5050 allows pi itself, and an angle already in range must come back unchanged).
Plain Python and numpy-free, so that the protocol layer can use them without loading the
compiled kernels.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, overload

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

__all__ = ["wrap_angle", "wrap_angle_closed"]

_TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(a: float) -> float: ...


@overload
def wrap_angle(a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...


def wrap_angle(a: float | npt.NDArray[np.float64]) -> float | npt.NDArray[np.float64]:
    """The angle ``a`` (rad; a float, or a float64 array element-wise) wrapped into
    ``[-pi, pi)``."""
    return (a + math.pi) % _TWO_PI - math.pi


def wrap_angle_closed(theta: float) -> float:
    """``theta`` (rad) wrapped into [-pi, pi] by an exact remainder: an angle in range comes
    back as it is (pi included), one out of range (a site's 3.1416) as ``theta - 2 pi k`` to
    the bit. Not the same numbers as :func:`wrap_angle`, which is why both exist."""
    wrapped = math.remainder(theta, math.tau)
    # remainder can give exactly +pi or -pi; both are in range
    return max(-math.pi, min(math.pi, wrapped))
