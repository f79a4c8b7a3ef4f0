"""Single-threaded BLAS during a solve: the matrices are small, and on a busy 2-core machine
threaded OpenBLAS made a 7-dof Newton solve 3× slower (0.56 s against 0.17 s)."""

from __future__ import annotations

from threadpoolctl import ThreadpoolController

__all__ = ["single_threaded_blas"]

_BLAS: list[ThreadpoolController] = []


def single_threaded_blas():
    """A context in which BLAS runs one thread (:mod:`threadpoolctl`). The controller, which
    finds the loaded BLAS libraries (≈ 0.35 ms, a few percent of a 7-dof Newton solve), is
    made once per process, on first use: after numpy and scipy.linalg are loaded."""
    if not _BLAS:
        _BLAS.append(ThreadpoolController())
    return _BLAS[0].limit(limits=1, user_api="blas")
