"""Objectivity of the hypoelastic (Jaumann, Hughes–Winget, updated-Lagrangian) stress update.

Reproduces the classical frame-indifference check (Hughes & Winget 1980; Belytschko, Liu &
Moran §5.9): a pre-stressed block moved as a rigid body must carry its stress along,
sigma(t) = R sigma0 R^T, so the invariants stay fixed. A rigid motion imposes no strain,
so any change is an error of the update. The 0.5 % tolerance is the issue's; the objective
update is exact up to round-off here (the mid-step gradient of a rigid rotation is exactly
skew, and its Cayley transform is exactly the rotation increment), hence the 1e-10 bound.
"""
import numpy as np
import pytest

from fem.studies import rigid_rotation_errors


def test_rigid_rotation_90_degrees_keeps_invariants():
    r = rigid_rotation_errors(np.pi / 2, 200)
    assert r["invariant_error"] < 5e-3 and r["frame_error"] < 5e-3     # the 0.5 %
    assert r["invariant_error"] < 1e-10 and r["frame_error"] < 1e-10   # and in fact exact


def test_rigid_rotation_360_degrees_in_steps_returns_the_stress():
    """A full turn in 360 steps, checked at every step (errors are maxima over the turn)."""
    r = rigid_rotation_errors(2 * np.pi, 360)
    assert np.allclose(r["R"], np.eye(3))
    assert r["invariant_error"] < 1e-10 and r["frame_error"] < 1e-10


@pytest.mark.parametrize("angle, steps", [(np.pi / 2, 200), (2 * np.pi, 360)])
@pytest.mark.parametrize("variant", [dict(objective=False), dict(updated_geometry=False)])
def test_non_objective_updates_fail_by_orders_of_magnitude(variant, angle, steps):
    """Dropping the W terms leaves sigma fixed in space (the body-frame stress is off by
    O(1)); gradients on the reference mesh turn the rotation into spurious strain (the
    invariants are off by O(E/sigma0))."""
    good = rigid_rotation_errors(angle, steps)
    bad = rigid_rotation_errors(angle, steps, **variant)
    worst_good = max(good["frame_error"], good["invariant_error"], 1e-16)
    worst_bad = max(bad["frame_error"], bad["invariant_error"])
    assert worst_bad > 0.1                    # fails the 0.5 % criterion by far
    assert worst_bad > 1e6 * worst_good       # "orders of magnitude"


def test_rotating_stretch_is_second_order_in_the_co_rotated_frame():
    """Stretch 0.2 % along (1, 1, 2) while turning 90° about (1, 2, 3): against the analytic
    Jaumann solution sigma = R C:(ln(1+e) n n) R^T, the co-rotated stress error falls by 4
    per halved step. Measured: 1.50e-5, 3.76e-6, 9.40e-7 in 50, 100, 200 steps (ratios
    4.00). Adding the mid-step increment unturned (Q sigma Q^T + dt C:D) left the stress
    half a rotation increment behind: 1.98e-3, 9.90e-4, 4.94e-4, ratios 2.00 (first order)."""
    from fem.studies import rotating_stretch_errors

    err = [rotating_stretch_errors(n) for n in (50, 100, 200)]
    print("rotating stretch errors", err)
    assert err[0] / err[1] > 3.8 and err[1] / err[2] > 3.8
    assert err[1] < 1.1e-5
