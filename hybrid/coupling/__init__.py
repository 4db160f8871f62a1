"""The overlap coupling of a discrete (MCA) region and a continuum (FEM) substrate.

Bridging-domain method (Xiao & Belytschko, CMAME 193 (2004) 1645): in the overlap both
models coexist; a weight α(x) ramps from 1 on the discrete side to 0 on the continuum side.
The discrete side's masses and forces are scaled by α, the continuum's by (1 − α), so the
Hamiltonian of the whole is

    H = Σ_a α_a ½ m_a |v_a|² + Σ_pairs α_ab U_ab + ∫ (1 − α) (½ ρ |v|² + W(ε)) dΩ.

Every overlap automaton a is tied to the continuum velocity interpolated at its reference
position (P1 weights N_I(X_a), built once) by a velocity constraint

    g_a = v_a − Σ_I N_I(X_a) v_I = 0,

enforced every step with exact Lagrange multipliers (a sparse SPD solve, factorised once):
``constraint.VelocityTie``. The rooms:

* ``protocol``   — the verbs each side offers the loop (a side can be mocked);
* ``weights``    — the ramp α(x) of a box-shaped discrete zone;
* ``constraint`` — the multiplier solve and the corrections of both sides' velocities;
* ``tie_kernels`` — its per-step loops, compiled (numba), over the nodal factor L D Lᵀ;
* ``model``      — ``CoupledStep``: one leapfrog step of the pair of participants, energies;
* ``damping``    — an optional fine-scale damping layer in front of the overlap (short waves
  the overlap mesh cannot carry absorbed there instead of reflected).

The time scheme (one step Δt, both sides leapfrog, design/coupling.md): (1) each side
evaluates its forces at x_n and kicks to trial half-step velocities v*; (2) the residual
g* = v*_a − N v*_I; (3) solve A λ' = g* with A = diag(1/m̃_a) + N diag(1/M̃_I) Nᵀ;
(4) v_a = v*_a − λ'_a/m̃_a, v_I = v*_I + (Nᵀ λ')_I / M̃_I, so that g = 0 exactly; (5) each
side drifts. The constraint impulses do no net work when g = 0 at the half step, so the sum
of the two weighted energies is conserved to the integrator's order.
"""
