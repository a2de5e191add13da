"""numpy.linalg's solve, inv, eigh and eigvalsh for one small float64 matrix, at LAPACK's cost.

On the solver's 9x9 and 3x3 matrices the public numpy.linalg functions spend longer checking
and converting their arguments and entering ``np.errstate`` than LAPACK spends on the work
(numpy 2.4, 9x9: np.linalg.solve 4.8 us, the gufunc it calls 1.3 us). These call the same
gufuncs (``numpy.linalg._umath_linalg``) in the same floating-point error state numpy.linalg
sets, built once instead of at every call, so the results are the same bits and the failures
the same exceptions: a singular matrix raises LinAlgError("Singular matrix"), a failed
eigen-decomposition LinAlgError("Eigenvalues did not converge"); NaN inputs give NaN outputs
from solve and inv (eigh and eigvalsh raise, as numpy's do).
Both are numpy internals: where either is missing (another numpy), the public functions are
used, with the same results.

Arguments must already be float64 arrays of the right shapes (a square matrix, a vector): the
callers are the solver's own arrays, and skipping those checks is the saving.
"""

from __future__ import annotations

import numpy as np
from numpy.linalg import LinAlgError


def _singular(err: str, flag: int) -> None:
    raise LinAlgError("Singular matrix")


def _not_converged(err: str, flag: int) -> None:
    raise LinAlgError("Eigenvalues did not converge")


try:
    from numpy._core.umath import _extobj_contextvar, _make_extobj
    from numpy.linalg import _umath_linalg as _gufuncs

    _SOLVE1, _INV, _EIGH, _EIGVALSH = _gufuncs.solve1, _gufuncs.inv, _gufuncs.eigh_lo, _gufuncs.eigvalsh_lo
    # the error state numpy.linalg's functions enter: LAPACK's failure (the invalid flag) calls
    # the handler, which raises; over/underflow inside LAPACK is not reported
    _ERRORS = dict(invalid="call", over="ignore", divide="ignore", under="ignore")
    _SINGULAR = _make_extobj(call=_singular, **_ERRORS)
    _NOT_CONVERGED = _make_extobj(call=_not_converged, **_ERRORS)
    FAST = True
except (ImportError, AttributeError, TypeError):
    FAST = False


def _lapack(gufunc, state, signature: str, *args):
    """gufunc(*args) in error state ``state``, restored afterwards (what np.errstate does)."""
    token = _extobj_contextvar.set(state)
    try:
        return gufunc(*args, signature=signature)
    finally:
        _extobj_contextvar.reset(token)


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with a x = b for a square a and a vector b, as ``np.linalg.solve``."""
    if not FAST:
        return np.linalg.solve(a, b)
    return _lapack(_SOLVE1, _SINGULAR, "dd->d", a, b)


def inv(a: np.ndarray) -> np.ndarray:
    """The inverse of a square a, as ``np.linalg.inv``."""
    if not FAST:
        return np.linalg.inv(a)
    return _lapack(_INV, _SINGULAR, "d->d", a)


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ascending eigenvalues and the eigenvectors (columns) of a symmetric a (its lower triangle), as ``np.linalg.eigh``."""
    if not FAST:
        return tuple(np.linalg.eigh(a))
    return _lapack(_EIGH, _NOT_CONVERGED, "d->dd", a)


def eigvalsh(a: np.ndarray) -> np.ndarray:
    """Ascending eigenvalues of a symmetric a (its lower triangle), as ``np.linalg.eigvalsh``."""
    if not FAST:
        return np.linalg.eigvalsh(a)
    return _lapack(_EIGVALSH, _NOT_CONVERGED, "d->d", a)
