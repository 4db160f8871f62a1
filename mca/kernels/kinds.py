"""Column layout of the per-kind constant table ``ktab (n_kinds, NCOL)`` float64.

A *kind* is one (body, material, packing, size) combination: every automaton of a kind has
the same constants, so the hot loops read one int32 ``kind[i]`` and a small table that stays
in cache instead of a dozen per-automaton arrays.
"""
A = 0          # half size a = d/2 (m)
C = 1          # c = 2G/a (Pa/m)
B = 2          # B = 2G − K·D (Pa)
TWO_G = 3      # 2G (Pa)
NDIR = 4       # coordination number N of the packing (−)
AREA = 5       # contact area S (m²)
INV_MASS = 6   # 1/m (1/kg)
INV_INERTIA = 7  # 1/J (1/(kg m²))
G = 8          # shear modulus (Pa)
ETA_N = 9      # normal viscosity η_n (Pa·s)
ETA_T = 10     # tangential viscosity η_t (Pa·s)
OMEGA0 = 11    # effective volume Ω0 (m³)
DIM = 12       # dimension D of the packing (−)
K = 13         # bulk modulus (Pa)
MASS = 14      # m (kg)
INERTIA = 15   # J (kg m²)
NCOL = 16

# Per kind-pair constants, appended to each kind's row: ktab[ka, PAIR_BASE + kb * NP + P_*].
# They turn the splits into multiply-adds (no division in the hot loops).
PAIR_BASE = NCOL
NP = 8
P_XI_ALPHA = 0   # ξ⁰_ab = α + β r: the geometric-split strain of a toward b (−)
P_XI_BETA = 1    # (1/m)
P_Q_ALPHA = 2    # q⁰_ab = α_q + β_q r (m)
P_Q_BETA = 3     # (−)
P_INV_CSUM = 4   # 1/(c_a + c_b) (m/Pa)
P_AREA = 5       # pair contact area min(S_a, S_b) (m²); interface bonds carry their own (shift[:, 4])
P_KR = 6         # bending/torsion stiffness (G_a + G_b) S²/(12 (a_a + a_b)) (N·m)
P_GSUM = 7       # G_a + G_b (Pa)


def pair_col(kb: int, c: int) -> int:
    """Column of pair constant ``c`` toward kind ``kb``."""
    return PAIR_BASE + kb * NP + c
