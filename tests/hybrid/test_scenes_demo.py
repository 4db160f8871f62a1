"""The contact demo on the engine's positions (hybrid.scenes_demo): a cone tip approaching a
slab. The Verlet list, advanced in the chunks its skin allows, must hold every pair in
contact (r ≤ q_ic + q_jc, brute force) at every chunk end, and must rebuild far less often
than every step."""
from hybrid.scenes_demo import run_demo


def test_tip_approach_contacts_found_with_few_rebuilds():
    report = run_demo(steps=130, verbose=False)
    assert report["missed"] == 0
    assert report["first_contact_step"] is not None and report["pairs_in_contact"] >= 1
    # rigid approach at 50 m/s, dt ≈ 5.5e-14 s: 2.8e-3 d per step, skin/2 = 0.05 d, so a
    # rebuild every ~9 steps at the doubled speed bound: ≤ 130/9 + 2 builds
    assert report["builds"] <= 130 / 9 + 2
