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
  another; where no folder is writable, each process compiles them).

Lazily: numba is imported, and a kernel compiled or loaded from the cache, at the kernel's
first call (about 1 s for the first kernel of a process: numba's import and set-up, then
some 20 ms per kernel), so a command that simulates nothing (``twin --version``, ``twin
list``, a refused input) never pays it.  At that first call the kernel replaces itself in
its module (and the kernels it calls in theirs) by numba's dispatcher, so the per-sample
calls go to numba directly.

Kernels take float64 arrays (and Python floats for constants); their loops run over the
first axis unless their docstring says otherwise.
"""

from __future__ import annotations

import contextlib
import functools
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_LOCK = threading.RLock()  # two threads calling a kernel first compile it once
_SET_UP = False  # numba's first dispatch in this process is done
_BLAS_PROBE = "scipy.linalg"  # what numba imports at its first dispatch to find a BLAS


class Kernel:
    """A function compiled by numba at its first call (see the module docstring).

    Args:
        fn: The plain Python function (numba's nopython subset).
    """

    def __init__(self, fn: Callable[..., Any]) -> None:
        functools.update_wrapper(self, fn)
        self.fn = fn
        self.compiled: Any = None

    def compile(self) -> Any:
        """The kernel's numba dispatcher, made once (the kernels it calls first)."""
        with _LOCK:
            if self.compiled is None:
                scope = self.fn.__globals__
                for name in self.fn.__code__.co_names:  # kernels this one calls
                    if isinstance(scope.get(name), Kernel):
                        scope[name] = scope[name].compile()
                self.compiled = _njit(self.fn)
                if scope.get(self.fn.__name__) is self:
                    scope[self.fn.__name__] = self.compiled
            return self.compiled

    def __call__(self, *args: Any) -> Any:
        """Calls the compiled kernel (compiling or loading it the first time)."""
        if self.compiled is None:
            with _first_dispatch():
                return self.compile()(*args)
        return self.compiled(*args)


@contextlib.contextmanager
def _first_dispatch() -> Iterator[None]:
    """Around a process's first kernel dispatch: numba sets up without importing scipy.

    At its first dispatch numba loads its implementations, and one of them imports
    ``scipy.linalg`` to look for a BLAS (0.3 to 0.4 s, a third of numba's start-up); no
    kernel of the twin uses one.  While that runs, ``scipy.linalg`` is marked absent (when
    no one has imported it yet) and is importable again right after; numba then uses its own
    loop for ``np.correlate``'s inner product, in this process only.
    """
    global _SET_UP
    if _SET_UP or _BLAS_PROBE in sys.modules:
        yield
        return
    with _LOCK:
        sys.modules[_BLAS_PROBE] = None  # type: ignore[assignment]
        try:
            yield
        finally:
            if sys.modules.get(_BLAS_PROBE, 0) is None:
                del sys.modules[_BLAS_PROBE]
            _SET_UP = True


def _njit(fn: Callable[..., Any]) -> Any:
    """Numba's njit with the options above; without the cache where no folder is writable."""
    import numba  # here, not at import: a process that runs no kernel never loads numba

    try:
        return numba.njit(cache=True, error_model="numpy", nogil=True)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, error_model="numpy", nogil=True)(fn)


def kernel(fn: F) -> F:
    """Declares ``fn`` one of the twin's kernels, compiled at its first call."""
    return Kernel(fn)  # type: ignore[return-value]
