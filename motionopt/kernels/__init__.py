"""Compiled (numba) recursion kernels on a :class:`motionopt.robot.RecursionModel`.

Batched over samples (``(N, nv)`` inputs, time samples first), serial per-sample loops,
world-frame formulation (see :mod:`motionopt.kernels._core`). The numpy recursions of
:mod:`motionopt.dynamics` are the readable reference these are tested against.
"""

from __future__ import annotations

import weakref

import numpy as np

from .cache import ensure_compiled

__all__ = [
    "banded_hessian",
    "contraction",
    "ensure_compiled",
    "first_and_contraction",
    "first_derivatives",
    "model_arrays",
    "rnea",
    "second_derivatives",
    "vjp",
    "weighted_vjp",
]


_ARRAYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def model_arrays(model, gravity: np.ndarray | None = None) -> tuple:
    """The kernels' model arguments from a RecursionModel (``gravity`` overrides ``model.gravity``).

    Returns ``(parents, joint_type, axis, placement_rotation, placement_translation, mass,
    mc_loc, Io_loc, armature, gravity)`` where ``mc_loc = m·lever`` and ``Io_loc`` is the
    rotational inertia about the joint origin, both in the joint frame. Kept per model
    (a RecursionModel is immutable) when ``gravity`` is not overridden.
    """
    if gravity is None:
        try:
            return _ARRAYS[model]
        except KeyError:
            out = _ARRAYS[model] = _model_arrays(model, None)
            return out
        except TypeError:  # not weak-referenceable or not hashable: no cache
            pass
    return _model_arrays(model, gravity)


def _arg(x, dtype=float) -> np.ndarray:
    """``x`` as a C-contiguous, writeable array of ``dtype`` (a copy only when needed).

    The kernels are compiled for exactly one signature, that of :func:`.cache._call_all`
    (writeable C arrays). numba types a read-only array differently (``readonly array``),
    and the RecursionModel's arrays are read-only: passed as they are, each kernel would
    compile a second time on its first real call.
    """
    if type(x) is np.ndarray and x.dtype == dtype and x.flags.c_contiguous and x.flags.writeable:
        return x  # the common case, without np.require's overhead (a few µs per argument)
    return np.require(x, dtype, ("C", "W"))


def _model_arrays(model, gravity: np.ndarray | None) -> tuple:
    m = _arg(model.mass)
    lever = np.asarray(model.lever, dtype=float)
    Ic = np.asarray(model.rotational_inertia, dtype=float)
    ll = np.einsum("ki,ki->k", lever, lever)
    Io_loc = Ic + m[:, None, None] * (ll[:, None, None] * np.eye(3) - lever[:, :, None] * lever[:, None, :])
    g = model.gravity if gravity is None else gravity
    return (
        _arg(model.parents, np.int64),
        _arg(model.joint_type, np.int64),
        _arg(model.axis),
        _arg(model.placement_rotation),
        _arg(model.placement_translation),
        m,
        _arg(m[:, None] * lever),
        _arg(Io_loc),
        _arg(model.armature),
        _arg(np.asarray(g, dtype=float).reshape(6)),
    )


def _call(kernel, *args):
    """Call a compiled kernel, re-raising what a signal handler raised during the call.

    A Python signal handler (Ctrl-C's KeyboardInterrupt, the CLI's SIGTERM handler) can run in
    the C-API calls that box a kernel's results; the dispatcher then reports a SystemError
    ("returned a result with an exception set") chained to the handler's exception. That
    exception is the one the caller must see.
    """
    try:
        return kernel(*args)
    except SystemError as exc:
        # the handler's exception may sit under several SystemErrors (numba's own helpers, e.g.
        # _numba_unpickle, report it the same way): walk the chain down to it
        cause = exc.__cause__ or exc.__context__
        while isinstance(cause, SystemError):
            cause = cause.__cause__ or cause.__context__
        if cause is not None:
            raise cause from None
        raise


def _states(*xs: np.ndarray) -> list[np.ndarray]:
    return [_arg(np.atleast_2d(x)) for x in xs]


def rnea(model, q, v, a, gravity=None) -> np.ndarray:
    """τ ``(N, nv)`` for ``q, v, a (N, nv)`` [rad, rad/s, rad/s² or m, m/s, m/s²]."""
    ensure_compiled()
    from .first_order import rnea_kernel

    return _call(rnea_kernel, *model_arrays(model, gravity), *_states(q, v, a))


def first_derivatives(model, q, v, a, gravity=None) -> tuple[np.ndarray, np.ndarray]:
    """``(tau (N, nv), dtau (N, nv, 3 nv))``, ``dtau[s, i, j] = ∂τ_i/∂p_j``, p = (q, q̇, q̈)."""
    ensure_compiled()
    from .first_order import first_order_kernel

    return _call(first_order_kernel, *model_arrays(model, gravity), *_states(q, v, a))


def vjp(model, q, v, a, lam, gravity=None) -> tuple[np.ndarray, np.ndarray]:
    """``(tau (N, nv), g (N, 3 nv))`` with ``g[s] = λ_sᵀ ∂τ/∂(q, q̇, q̈)`` (reverse mode, O(nv))."""
    ensure_compiled()
    from .reverse import vjp_kernel

    return _call(vjp_kernel, *model_arrays(model, gravity), *_states(q, v, a, lam))


def weighted_vjp(model, q, v, a, weights, node_weights, gravity=None) -> tuple[np.ndarray, ...]:
    """``(tau, lam, g)``: τ, λ_s = node_weights_s · weights ⊙ τ_s and g_s = λ_sᵀ ∂τ/∂(q, q̇, q̈),
    ``(N, nv), (N, nv), (N, 3 nv)``, in one pass (J and ∇J of the paper's eq. 13)."""
    ensure_compiled()
    from .reverse import weighted_vjp_kernel

    w = _arg(np.reshape(weights, -1))
    c = _arg(np.reshape(node_weights, -1))
    return _call(weighted_vjp_kernel, *model_arrays(model, gravity), *_states(q, v, a), w, c)


def first_and_contraction(model, q, v, a, lam, gravity=None) -> tuple[np.ndarray, ...]:
    """``(dtau (N, nv, 3 nv), qq, vv, qv, aq)``: first derivatives and the λ-contraction in one pass."""
    ensure_compiled()
    from .second_order import first_and_contraction_kernel

    return _call(first_and_contraction_kernel, *model_arrays(model, gravity), *_states(q, v, a, lam))


def contraction(model, q, v, a, lam, gravity=None) -> tuple[np.ndarray, ...]:
    """Σ_i λ_i ∂²τ_i as ``(qq, vv, qv, aq)``, each ``(N, nv, nv)``; ``qv[s, j, l]`` is
    ∂²/∂q_j∂q̇_l, ``aq[s, j, l]`` is ∂²/∂q̈_j∂q_l."""
    ensure_compiled()
    from .second_order import contraction_kernel

    return _call(contraction_kernel, *model_arrays(model, gravity), *_states(q, v, a, lam))


def second_derivatives(model, q, v, a, gravity=None) -> tuple[np.ndarray, ...]:
    """The full tensors ``(qq, vv, qv, aq)``, each ``(N, nv, nv, nv)``, ``[s, i, j, l] = ∂²τ_i/∂x_j∂y_l``."""
    ensure_compiled()
    from .second_order import second_order_kernel

    return _call(second_order_kernel, *model_arrays(model, gravity), *_states(q, v, a))


def banded_hessian(dtau, beta, node_weights, weights, blocks, m: int, quadrature: int) -> np.ndarray:
    """The Hessian of J (eq. 14) over all ``m`` control points, ``(m nv, m nv)``, from the
    node blocks: ``dtau (N, nv, 3 nv)``, ``beta (3, N, d + 1)`` (SplineBasis.local), the
    quadrature ``node_weights (N,)``, the diagonal ``weights (nv,)`` of W and, for the exact
    Hessian, ``blocks = (qq, vv, qv, aq)`` of the λ-contraction (``None``: Gauss–Newton)."""
    ensure_compiled()
    from .assembly import hessian_kernel, span_rows_kernel

    N, n = dtau.shape[:2]
    exact = blocks is not None
    if exact:
        qq, vv, qv, aq = (_arg(b) for b in blocks)
    else:  # typed placeholders the kernel does not read
        qq = vv = qv = aq = np.zeros((N, n, n))
    beta = _arg(beta)
    T, TW = _call(span_rows_kernel, _arg(dtau), beta, _arg(node_weights), _arg(weights), int(quadrature))
    gauss_newton = np.matmul(TW.transpose(0, 2, 1), T)  # Σ_k w_k T_kᵀ W T_k per span
    return _call(hessian_kernel, gauss_newton, beta, qq, vv, qv, aq, int(m), int(quadrature), exact)
