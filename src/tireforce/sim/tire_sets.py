"""Named tyre parameter sets of the simulator (``tireforce simulate --tire NAME``,
``tireforce validate --tire NAME``): the force characteristics of :class:`TireParams` only.
The rolling radius and the wheel's inertia are the vehicle file's (the true car's), so a car
runs on any set; :data:`DEFAULT_TIRE` is the one every scenario had before there were two.

==========================  ===============================  ===============================
quantity                    ``touring_215_55r17`` (default)  ``compact_205_60r15``
==========================  ===============================  ===============================
Fz0                         4000 N                           4000 N (FNOMIN)
cornering stiffness at Fz0  64.7 kN/rad (16.2 /rad)          53.3 kN/rad (13.3 /rad)
its peak over load at       1.6 Fz0                          1.715 Fz0 (PKY2)
peak friction x / y         1.00 / 1.00 x mu_road            1.042 / 0.879 x mu_road
load sensitivity of mu      -0.08 per dFz/Fz0                -0.0645 (PDY2)
slip stiffness              20 Fz                            21.7 Fz (PKX1)
shape C_y, E_y / C_x, E_x   1.30, -0.50 / 1.65, 0            1.337, -0.806 / 1.579, 0.111
combined Fx: B, C, E        12 cos(atan 10 k), 1, 0          13.05 cos(atan 9.72 k), 1, -0.44
combined Fy: B, C, E        10 cos(atan 8 a), 1, 0           10.62 cos(atan 7.82 a), 1.059,
                                                             0.315
==========================  ===============================  ===============================

Sources:

* ``touring_215_55r17``: :class:`TireParams`'s defaults, a 215/55 R17 touring tyre of a
  mid-size sedan (the reference car's), coefficients of the magnitudes of Pacejka, Tire and
  Vehicle Dynamics (3rd ed., 2012), ch. 4 and App. 3, rounded.
* ``compact_205_60r15``: the MF 6.1 example tyre of Pacejka's App. 3, a measured 205/60 R15
  passenger tyre at 200 kPa (the public ``sample.tir`` of the MF-Tyre distribution and of
  open tools such as Modelica's ExternData): its pure-slip and combined-slip coefficients at
  zero camber, the nominal pressure and Fz0, as this model's structure has them (PKY1, PKY2,
  PDY1, PDY2, PCY1, PEY1; PKX1, PDX1, PCX1, PEX1; RBX1, RBX2, RCX1, REX1; RBY1, RBY2, RCY1,
  REY1). Dropped: the shifts, camber, the load dependence of the shape factors (PEY2, PKX2,
  PKX3, REX2, REY2) and Fx's own load sensitivity (PDX2 -0.083, next to PDY2's -0.0645:
  one value serves both here). A compact car's tyre: softer in cornering (-18 % at Fz0), less
  lateral grip (0.88 against 1.0), more longitudinal (1.04), less load-sensitive, with
  curvature in its combined-slip weighting.
"""

from __future__ import annotations

from tireforce.sim.tire import TireParams

TIRES: dict[str, TireParams] = {
    "touring_215_55r17": TireParams(),
    "compact_205_60r15": TireParams(
        nominal_load_n=4000.0, mu_load_sensitivity=-0.0645, k_alpha=15.32, k_alpha_load=1.715,
        k_kappa=21.69, c_y=1.337, e_y=-0.806, c_x=1.579, e_x=0.111,
        r_bx1=13.05, r_bx2=9.72, r_cx1=1.0, r_ex1=-0.44,
        r_by1=10.62, r_by2=7.82, r_cy1=1.059, r_ey1=0.315,
        mu_x_scale=1.042, mu_y_scale=0.879),
}
"""The simulator's tyre sets by name (the module docstring's table)."""

DEFAULT_TIRE = "touring_215_55r17"
"""The set the simulator uses unless told otherwise (the reference car's tyre)."""
