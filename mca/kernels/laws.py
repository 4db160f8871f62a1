"""Tier-1 laws of the MCA model: small functions of per-pair scalars (design/mca-model.md).

Conventions: compression positive for the normal specific stress σ (Pa); ``a = d/2`` is the
half size of an automaton (m); ``c = 2G/a`` (Pa/m) and ``B = 2G − K·D`` (Pa) are per-kind
constants; ξ̄ is the automaton's mean strain (−).
"""

from .jit import jit_inline


@jit_inline
def geometric_split(r, a_i, c_i, a_j, c_j):
    """Distance from centre i to the contact point at equal mean strains (m).

    .. math:: q^0_{ij} = \\frac{c_i a_i + c_j (r_{ij} - a_j)}{c_i + c_j}

    The split at which the two automata's stresses are equal when ξ̄_i = ξ̄_j = 0: r/2 for
    identical automata, stiffness-weighted otherwise (mca-model §3). The mean strains are
    built from this split (see kernels/step.py for why).
    """
    return (c_i * a_i + c_j * (r - a_j)) / (c_i + c_j)


@jit_inline
def equal_stress_split(r, a_i, c_i, B_i, xi_i, a_j, c_j, B_j, xi_j):
    """Contact-point distance q_ij from centre i that makes σ_ij = σ_ji (m).

    .. math::
        σ_{ij} = -c_i (q_{ij} - a_i) + B_i \\bar ξ_i = -c_j (r - q_{ij} - a_j) + B_j \\bar ξ_j
        \\Rightarrow q_{ij} = \\frac{c_i a_i + c_j (r - a_j) + B_i \\bar ξ_i - B_j \\bar ξ_j}{c_i + c_j}

    (mca-model §3: σ_ij = −2G_i(ξ_ij − ξ̄_i) + P_i with P_i = −K_i D ξ̄_i, ξ_ij = (q_ij − a_i)/a_i.)
    """
    return (c_i * a_i + c_j * (r - a_j) + B_i * xi_i - B_j * xi_j) / (c_i + c_j)


@jit_inline
def central_stress(q, a_i, c_i, B_i, xi_i):
    """Normal specific stress automaton i exerts across the contact (Pa, compression +).

    .. math:: σ_{ij} = -2 G_i (ξ_{ij} - \\bar ξ_i) - K_i D \\bar ξ_i = -c_i (q_{ij} - a_i) + B_i \\bar ξ_i
    """
    return -c_i * (q - a_i) + B_i * xi_i


@jit_inline
def mean_strain_with_free_faces(sum_xi, n_linked, n_dirs, B_i, two_G_i, p_ext):
    """Mean strain ξ̄_i including the empty bond directions of a free surface (−).

    Each of the ``n_f = N − n_linked`` empty directions has the zero-traction strain
    ξ_ic = ξ̄_i B_i/(2G_i) − P_ext/(2G_i) (mca-model §5), so

    .. math:: \\bar ξ_i \\left(N - n_f \\frac{B_i}{2G_i}\\right) = \\sum_{linked} ξ_{ij} - n_f \\frac{P_{ext}}{2G_i}
    """
    n_free = n_dirs - n_linked
    return (sum_xi - n_free * p_ext / two_G_i) / (n_dirs - n_free * B_i / two_G_i)


@jit_inline
def free_face_strain(xi_bar, B_i, two_G_i, p_ext):
    """Strain ξ_ic of an empty bond direction (zero traction against P_ext), mca-model §5."""
    return (xi_bar * B_i - p_ext) / two_G_i
