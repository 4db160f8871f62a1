"""The contact demo on the engine's positions (mca.contact_demo): a cone tip approaching a
slab. The Verlet list, advanced in the chunks its skin allows, must hold every pair in
contact (r ≤ q_ic + q_jc, brute force) at every chunk end, and must rebuild far less often
than every step."""
from mca.contact_demo import run_demo


def test_tip_approach_contacts_found_with_few_rebuilds():
    # 180 steps of dt = dt_stable/2 ≈ 4.35e-14 s (the rigorous stable bound; first contact
    # measured at step 146)
    report = run_demo(steps=180, verbose=False)
    assert report["missed"] == 0
    assert report["first_contact_step"] is not None and report["pairs_in_contact"] >= 1
    # rigid approach at 50 m/s: 50 dt = 2.2e-3 d per step, skin/2 = 0.05 d, so a rebuild
    # every ~11 steps at the doubled speed bound (measured: 9 builds in 180 steps)
    per_build = 0.05e-9 / (2 * 50.0 * report["dt_s"])
    assert report["builds"] <= report["steps"] / per_build + 2
