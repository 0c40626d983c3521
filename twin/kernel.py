"""The one decorator of the twin's compiled kernels (numba), and why they exist.

A run of the rig at 2.9 kHz does a few dozen arithmetic operations per variant and sample.
As numpy calls on (B,) arrays each costs about 0.5 us of dispatch whatever B is, so a
single run (B = 1) spent about 2/3 of its time outside the physics.  The per-sample stages
(the sensors, the D/A, the Sec IV disturbance, the reduced dynamics of eq. (39), the
paper's control laws, the run monitor's test) are therefore loops over the batch axis
compiled with numba: one loop for B = 1 and B > 1, written once, and called from numpy
code wherever the same quantity is needed (``twin.plant.dynamics.reduced`` is the kernel).

The kernels keep numpy's floating-point semantics exactly, so the results are the same
bits as the numpy expressions they replaced (tests/test_pinned.py):

* ``error_model="numpy"``: a division by zero gives inf or nan as in numpy (numba's default
  raises ``ZeroDivisionError``);
* no ``fastmath``: no reassociation and no fused multiply-add contraction, each product and
  sum is rounded in the order written, as numpy evaluates the expression;
* ``cache=True``: each kernel compiles once per installation (about 2 s in all, the first
  time) and is loaded from numba's cache afterwards (``__pycache__`` beside the module, or
  the user's cache folder when the package folder is read-only; ``NUMBA_CACHE_DIR`` sets
  another).

Kernels take float64 arrays (and Python floats for constants); their loops run over the
first axis unless their docstring says otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """Compiles ``fn`` as one of the twin's kernels (the options above).

    Where no cache folder is writable (a read-only install and no writable home), numba
    refuses ``cache=True``; the kernel then compiles in each process (a few seconds).
    """
    try:
        return numba.njit(cache=True, error_model="numpy", nogil=True)(fn)  # type: ignore[no-any-return]
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, error_model="numpy", nogil=True)(fn)  # type: ignore[no-any-return]
