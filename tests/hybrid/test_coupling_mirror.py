"""Symmetry (mirror) planes through a row of automaton centres in a coupled layout
(hybrid.coupling.mirror, partition.Layout.mirror): where the centres go, which weights the
plane automata get. The physics of the planes is checked by the Lamb study's hybrid tests
(tests/hybrid/test_study_lamb.py: masses tile the quarter cube; the zone follows the full
automata run)."""
import numpy as np
import pytest

from hybrid.coupling import mirror
from hybrid.coupling.overlap import automata_weights
from hybrid.coupling.partition import Layout
from mca.errors import InputError

D = 1e-3


def quarter_layout(**kw):
    return Layout(body=((0.0, 0.0, -20 * D), (20 * D, 20 * D, 0.5 * D)),
                  zone=((0.0, 0.0, -5.5 * D), (5.5 * D, 5.5 * D, 0.5 * D)), d=D,
                  overlap_rows=4, h=D, **kw)


def test_mirror_planes_carry_the_first_row_of_centres():
    plain, mirrored = quarter_layout(), quarter_layout(mirror=(0, 1))
    assert np.allclose(plain.lattice_box[0], (0.5 * D, 0.5 * D, -9.0 * D))
    assert np.allclose(mirrored.lattice_box[0], (0.0, 0.0, -9.0 * D))
    assert np.allclose(mirrored.lattice_box[1], plain.lattice_box[1])
    # the zone is open at the planes and the top: α = 1 up to them
    ramp = mirrored.ramp()
    assert ramp.open_lo[:2] == (True, True) and ramp.open_hi[2]
    assert ramp(np.array([[0.0, 0.0, 0.0]]))[0] == 1.0


def test_mirror_plane_must_touch_the_zone():
    with pytest.raises(InputError, match="mirror: the zone must touch"):
        Layout(body=((0.0,) * 3, (20 * D,) * 3), zone=((2 * D,) * 3, (8 * D,) * 3), d=D,
               overlap_rows=2, h=D, mirror=(0,))
    with pytest.raises(InputError, match="mirror: expected distinct axes"):
        quarter_layout(mirror=(0, 0))


def test_plane_weights_are_the_mirror_orbit_fractions_times_alpha():
    """SC lattice of the quarter layout: ½ on a plane, ¼ on the axis, bonds ½ per plane both
    ends lie on; the product with the overlap weights (mass, pair, many-body)."""
    from mca.lattice import fill
    from mca.packings import get_packing
    from mca.system import Body, System
    from mca.materials import Material
    lay = quarter_layout(mirror=(0, 1))
    steel = Material(K=170e9, G=79e9, rho=7800.0, name="steel")
    s = System([Body("b", lay.lattice_box, steel, "sc", D, origin=(0.0, 0.0, 0.0))],
               rotation="explicit")
    X = s.reference_positions
    assert len(X) == len(fill(lay.lattice_box, get_packing("sc"), D, origin=(0, 0, 0)))
    sets = mirror.plane_sets(X, [(0, 0.0), (1, 0.0)], D)
    s_a, s_ab = mirror.plane_weights(s.n, sets, s.pair_i, s.pair_j)
    on_x, on_y = np.abs(X[:, 0]) < 1e-9, np.abs(X[:, 1]) < 1e-9
    assert np.array_equal(s_a, 0.5 ** (on_x.astype(int) + on_y))
    both_x = on_x[s.pair_i] & on_x[s.pair_j]
    both_y = on_y[s.pair_i] & on_y[s.pair_j]
    assert np.array_equal(s_ab, 0.5 ** (both_x.astype(int) + both_y))
    w = automata_weights(lay.ramp(), X, s.pair_i, s.pair_j)
    mass, pair, many = mirror.combined_weights(w, s_a, s_ab, s.pair_i, s.pair_j)
    assert np.array_equal(mass, s_a * w.mass) and np.array_equal(pair, s_ab * w.pair)
    # many-body: the mean of the α pair weights (the engine's default), times s_a
    k = int(np.flatnonzero(on_x & on_y & (w.alpha < 1))[0])
    mine = (s.pair_i == k) | (s.pair_j == k)
    assert many[k] == pytest.approx(0.25 * w.pair[mine].mean(), rel=1e-14)
    mirror.hold_planes(s, sets, "explicit")
    assert np.all(s.bc_mask[sets[0][1]][:, [0, 4, 5]] == 1.0)
    assert np.all(s.bc_mask[sets[1][1]][:, [1, 3, 5]] == 1.0)
    free_x = np.setdiff1d(sets[0][1], sets[1][1])
    assert np.all(s.bc_mask[free_x][:, [1, 2, 3]] == 0.0)
