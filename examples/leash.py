"""A user-defined PCBF: a planar robot on a leash whose anchor slides along a rail.

The robot (single integrator, ẋ = u, |u_i| ≤ 1 m/s) must stay within R = 1 m of an anchor
k ∈ R². The anchor is the PCBF parameter: it may move (k̇ is chosen by the filter) but must
stay on the rail 0 ≤ k_x ≤ 3, |k_y| ≤ 0.5. h(x, k) = R² − ‖x − k‖² is a CBF for every fixed k
(u = k − x points inward), so it is a valid PCBF (paper Definition 2). Only values are
written: the library derives every derivative and keeps h ≥ 0 at every sample.
"""

import casadi as ca
import numpy as np

from pcbf_rt import Model, SafetyFilter

R = 1.0  # leash length [m]

m = Model("leash", mu=0.5, alpha=2.0, alpha_rho=1.0)    # μ‖k̇‖², α(h) = 2h, α_ρ(ρ) = ρ
x = m.state("x", "y")
u = m.input("vx", "vy", lo=-1.0, hi=1.0)                # |u_i| ≤ 1 m/s
k = m.param("anchor_x", "anchor_y", init=(0.0, 0.0))    # the PCBF parameter
m.dynamics(u)                                           # ẋ = f(x) + g(x) u
m.barrier("leash", R**2 - ca.sumsqr(x - k))             # h = min of the pieces (one here)
m.rho("rail_start", k[0])                               # ρ_i(k) ≥ 0: the rail
m.rho("rail_end", 3.0 - k[0])
m.rho("rail_low", 0.5 + k[1])
m.rho("rail_high", 0.5 - k[1])

flt = SafetyFilter(m, backend="daqp", dt=0.01)          # compile once
goal = np.array([6.0, 2.0])
xs = np.zeros(2)
for step in range(1000):                                # 10 s of a 100 Hz loop
    t = step * 0.01
    u_ref = np.clip(goal - xs, -1.0, 1.0)               # a naive go-to-goal controller
    u_safe = flt(xs, u_ref, t)                          # safe input; k advances by dt
    xs = xs + 0.01 * u_safe                             # the plant (exact for ẋ = u)
info = flt.last
print(f"status={info.status.value} h={info.h:.4f} anchor={flt.k.round(3)} x={xs.round(3)}")
