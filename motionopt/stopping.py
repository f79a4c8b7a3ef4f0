"""When a solve has converged: the paper's absolute rule and a scale-free relative rule.

- ``absolute`` (the paper's, section 4): ‖∇J‖₂ < tol, with tol in the units of ∇J
  [N²·m²·s / rad]. It depends on the robot's scale: on a light robot (J ≈ 0.01) ‖∇J‖ is
  below 1e-2 far from the optimum, on a heavy one it may stay above it at rounding level.
- ``relative``: ‖∇J‖₂ ≤ rtol · J_ref with J_ref = max(|J|, 1e-6·|J₀|) (J₀ at the start of
  the solve), i.e. a gradient per radian of x below a fraction rtol of the effort. Scaling
  every mass and inertia (or W) by s scales J, ∇J and ∇²J by s² (or s) alike, so the rule,
  and with it the iterates and the iteration count of a method that is itself scale
  invariant (Newton, trust-region Newton), do not change. Near a minimum
  J − J* ≈ ½∇Jᵀ∇²J⁻¹∇J ≤ ½ rtol² J² / λ_min, far below rtol·J. The floor 1e-6·|J₀| keeps a
  problem whose optimum is J* = 0 finite.

Methods with a Hessian also stop, under either rule, once J cannot decrease any more at the
precision of floating point (see :data:`ROUNDING`); under the relative rule that counts as
converged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ROUNDING", "StoppingRule"]

# a predicted decrease below ROUNDING·|J| is within the rounding of J itself (the quadrature
# sum of a few hundred terms): a Newton step that small cannot be verified
ROUNDING = 1e-14
J_FLOOR = 1e-6  # relative rule: J_ref = max(|J|, J_FLOOR·|J₀|)


@dataclass(frozen=True)
class StoppingRule:
    """``kind`` (``"relative"`` or ``"absolute"``, :data:`motionopt.spec.STOPPING_RULES`) with its
    tolerance: ``tol`` for ``absolute`` [units of ∇J], ``rtol`` for ``relative`` [1/rad: gradient per
    radian over J]; ``f0`` is J at the start."""

    kind: str
    tol: float
    rtol: float
    f0: float = 0.0

    def threshold(self, f: float) -> float:
        """The ‖∇J‖ below which the run has converged at J = f."""
        if self.kind == "absolute":
            return self.tol
        return self.rtol * max(abs(float(f)), J_FLOOR * abs(float(self.f0)))

    def met(self, f: float, g: np.ndarray) -> bool:
        gnorm = float(np.linalg.norm(g))
        t = self.threshold(f)
        return gnorm < t if self.kind == "absolute" else gnorm <= t

    def describe(self, f: float, g: np.ndarray) -> str:
        """``converged: …`` with the numbers of the rule."""
        gnorm = float(np.linalg.norm(g))
        if self.kind == "absolute":
            return f"converged: ‖g‖ = {gnorm:.3g} < tol = {self.tol:g}"
        return f"converged: ‖g‖ = {gnorm:.3g} ≤ rtol·|J| = {self.rtol:g}·{max(abs(f), J_FLOOR * abs(self.f0)):.6g}"

    def not_met(self, f: float, g: np.ndarray) -> str:
        """``‖g‖ = … ≥ …`` for a message of a run that did not converge."""
        gnorm = float(np.linalg.norm(g))
        if self.kind == "absolute":
            return f"‖g‖ = {gnorm:.3g} ≥ tol = {self.tol:g}"
        return f"‖g‖ = {gnorm:.3g} > rtol·|J| = {self.threshold(f):.3g}"
