"""A user-defined PCBF: a planar robot on a leash whose anchor slides along a rail.

The robot (single integrator, ẋ = u, |u_i| ≤ 1 m/s) must stay within R = 1 m of an anchor
k ∈ R². The anchor is the PCBF parameter: it may move (k̇ is chosen by the filter) but must
stay on the rail 0 ≤ k_x ≤ 3, |k_y| ≤ 0.5. h(x, k) = R² − ‖x − k‖² is a CBF for every fixed k
(u = k − x points inward), so it is a valid PCBF (paper Definition 2).
"""

import numpy as np

from pcbf_rt import InputPolytope, Problem, SafetyFilter, ScalarParamConstraint, SmoothPiece

R = 1.0  # leash length [m]

leash = SmoothPiece(
    "leash",
    value=lambda x, k, t: R**2 - (x - k) @ (x - k),
    grad_x=lambda x, k, t: -2.0 * (x - k),
    grad_k=lambda x, k, t: 2.0 * (x - k),
    # one-step truncation of h under a held step is −dt²‖u − k̇‖²: bound ‖u − k̇‖² ≤ 8
    sampled_margin=8.0,
)


def rail(name, const, weights):
    """ρ(k) = const + wᵀk ≥ 0: one side of the rail."""
    w = np.array(weights, dtype=float)
    return ScalarParamConstraint(name, value=lambda k, t: const + w @ k,
                                 grad_k=lambda k, t: w)


problem = Problem(
    f=lambda x: np.zeros(2),                 # ẋ = f(x) + g(x) u
    g=lambda x: np.eye(2),
    n_x=2,
    inputs=InputPolytope.box(-1.0, 1.0, m=2),
    params=2,                                # k ∈ R² (Euclidean)
    barrier=[leash],                         # h = min of the pieces (one here)
    rho=[rail("rail_start", 0.0, (1, 0)), rail("rail_end", 3.0, (-1, 0)),
         rail("rail_low", 0.5, (0, 1)), rail("rail_high", 0.5, (0, -1))],
    mu=0.5, alpha=2.0, alpha_rho=1.0,        # μ‖k̇‖², α(h) = 2h, α_ρ(ρ) = ρ
    k0=[0.0, 0.0],
    state_names=("x", "y"), param_names=("anchor_x", "anchor_y"),
)

flt = SafetyFilter(problem, backend="daqp", dt=0.01)   # compile once
goal = np.array([6.0, 2.0])
x = np.zeros(2)
for step in range(1000):                                # 10 s of a 100 Hz loop
    t = step * 0.01
    u_ref = np.clip(goal - x, -1.0, 1.0)                # a naive go-to-goal controller
    u = flt(x, u_ref, t)                                # safe input; k advances by dt
    x = x + 0.01 * u                                    # the plant (exact for ẋ = u)
info = flt.last
print(f"status={info.status.value} h={info.h:.4f} anchor={flt.k.round(3)} x={x.round(3)}")
