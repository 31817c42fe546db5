"""Tire forces: Pacejka's Magic Formula with combined slip and load-dependent stiffness and
friction (after Pacejka, Tire and Vehicle Dynamics, 3rd ed., ch. 4, the MF 5.2 structure
without shifts, camber and turn slip; coefficients of a passenger-car tire, 205-225 mm wide).

Pure slip, at load Fz with dfz = (Fz - Fz0) / Fz0:

* friction  mu(Fz) = mu_road * (1 + mu_load_sensitivity * dfz)   (less grip per N when loaded),
  times the tyre's own peak factor per direction (``mu_x_scale``, ``mu_y_scale``; 1 for the
  default tyre)
* cornering stiffness  K_alpha = k_alpha * Fz0 * sin(2 atan(Fz / (k_alpha_load * Fz0)))
* slip stiffness       K_kappa = k_kappa * Fz
* F0 = D sin(C atan(B s - E (B s - atan(B s)))), D = mu Fz, B = K / (C D)

Combined slip, the MF 5.2 weighting functions without shifts:
``Fx = Fx0 cos(C_xa atan(B_xa alpha - E_xa (B_xa alpha - atan(B_xa alpha))))``,
B_xa = r_bx1 cos(atan(r_bx2 kappa)), C_xa = r_cx1, E_xa = r_ex1;
``Fy = Fy0 cos(C_yk atan(B_yk kappa - E_yk (B_yk kappa - atan(B_yk kappa))))``,
B_yk = r_by1 cos(atan(r_by2 alpha)), C_yk = r_cy1, E_yk = r_ey1 (C = 1, E = 0: the cosine of
the arctangent alone, the default tyre's).

Named parameter sets, each with its sources: :mod:`tireforce.sim.tire_sets`.

Slip: kappa = (omega Re - v_x) / |v_x|, alpha = atan(v_y / |v_x|) in the wheel frame; the force
opposes the lateral sliding (Fy < 0 for alpha > 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class TireParams:
    nominal_load_n: float = 4000.0
    """Fz0."""
    mu_load_sensitivity: float = -0.08
    """d mu / d dfz: a loaded tire grips less per newton (what makes load transfer matter)."""
    k_alpha: float = 18.0
    """Cornering stiffness at Fz0 is k_alpha * Fz0 * sin(2 atan(1 / k_alpha_load)) [N/rad]:
    65 kN/rad for the defaults, a 215/55 R17 touring tire."""
    k_alpha_load: float = 1.6
    """Load at which the cornering stiffness peaks, in units of Fz0."""
    k_kappa: float = 20.0
    """Longitudinal slip stiffness per newton of load [1/unit slip]."""
    c_y: float = 1.3
    e_y: float = -0.5
    c_x: float = 1.65
    e_x: float = 0.0
    r_bx1: float = 12.0
    r_bx2: float = 10.0
    r_by1: float = 10.0
    r_by2: float = 8.0
    r_cx1: float = 1.0
    """Shape factor C_xa of the combined-slip weighting of Fx (MF RCX1)."""
    r_ex1: float = 0.0
    """Curvature factor E_xa of the combined-slip weighting of Fx (MF REX1)."""
    r_cy1: float = 1.0
    """Shape factor C_yk of the combined-slip weighting of Fy (MF RCY1)."""
    r_ey1: float = 0.0
    """Curvature factor E_yk of the combined-slip weighting of Fy (MF REY1)."""
    mu_x_scale: float = 1.0
    """The tyre's longitudinal peak friction relative to the road's mu (MF PDX1 / LMUX)."""
    mu_y_scale: float = 1.0
    """The tyre's lateral peak friction relative to the road's mu (MF PDY1 / LMUY)."""
    min_speed_mps: float = 1.0
    """Slip is computed with at least this speed in the denominator (no 0/0 at standstill)."""


def tire_forces(p: TireParams, fz_n: float, kappa: float, alpha_rad: float,
                mu: float) -> tuple[float, float]:
    """(Fx, Fy) [N] in the wheel frame for load ``fz_n``, slip ratio and slip angle."""
    if fz_n <= 0.0:
        return 0.0, 0.0  # wheel lifted
    fz0 = p.nominal_load_n
    dfz = (fz_n - fz0) / fz0
    d = mu * (1.0 + p.mu_load_sensitivity * dfz) * fz_n  # D = mu(Fz) Fz
    # lateral, pure slip
    d_y = d * p.mu_y_scale
    k_a = p.k_alpha * fz0 * math.sin(2.0 * math.atan(fz_n / (p.k_alpha_load * fz0)))
    b_y = k_a / (p.c_y * d_y)
    bs = b_y * alpha_rad
    fy0 = -d_y * math.sin(p.c_y * math.atan(bs - p.e_y * (bs - math.atan(bs))))
    # longitudinal, pure slip
    d_x = d * p.mu_x_scale
    b_x = p.k_kappa * fz_n / (p.c_x * d_x)
    bs = b_x * kappa
    fx0 = d_x * math.sin(p.c_x * math.atan(bs - p.e_x * (bs - math.atan(bs))))
    # combined slip (MF 5.2 weighting functions)
    bs = p.r_bx1 * math.cos(math.atan(p.r_bx2 * kappa)) * alpha_rad
    g_xa = math.cos(p.r_cx1 * math.atan(bs - p.r_ex1 * (bs - math.atan(bs))))
    bs = p.r_by1 * math.cos(math.atan(p.r_by2 * alpha_rad)) * kappa
    g_yk = math.cos(p.r_cy1 * math.atan(bs - p.r_ey1 * (bs - math.atan(bs))))
    return fx0 * g_xa, fy0 * g_yk
