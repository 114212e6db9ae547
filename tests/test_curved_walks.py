"""The curved walks and walking turns (issue 27): G1 clips with rigid bones, turning the way their name says by the
side check's judge, feet as still as in the straight walks; texts that read as one step; and every clip of the
older categories drawn, scripted and described exactly as before the new categories existed."""
import numpy as np
import pytest

from motiongen.data import motions as M
from motiongen.data.corpus import Solver, make_clip, make_clips

# The categories the corpus builder drew for clips 0-29 of seed 0 before the new categories existed (git bdada79,
# first draws before any retry; the built data/corpus has these clips).
OLD_DRAWS_SEED0 = [
    "bend_sideways", "jump_forward", "raise_both_arms+walk_forward", "jump_in_place", "squat", "march_in_place",
    "bend_sideways", "twist_torso+turn_right+bend_sideways", "jump_in_place", "raise_both_arms", "kick",
    "raise_both_arms", "raise_left_arm", "walk_backward", "turn_left", "pick_up", "clap", "bend_sideways", "lunge",
    "balance_one_leg+raise_left_arm", "bow", "wave_left", "bend_sideways", "wave_left", "turn_right", "lunge", "point",
    "twist_torso", "wave_right", "balance_one_leg+raise_left_arm"]


@pytest.fixture(scope="module")
def solver():
    return Solver()


def test_new_categories_are_the_curved_walks_and_come_last():
    assert M.NEW_CATEGORIES == ("walk_curve_left", "walk_curve_right", "walk_circle_left", "walk_circle_right",
                                "walk_turn_left", "walk_turn_right")
    assert list(M.CATEGORIES)[:len(M.BASE_CATEGORIES)] == list(M.BASE_CATEGORIES) and len(M.BASE_CATEGORIES) == 30
    x, y, yaw = M.path_pose([("arc", 1.0, np.pi / 2, -1.0)], np.pi / 2)  # a right quarter circle of radius 1
    assert np.allclose([x, y, yaw], [1.0, -1.0, -np.pi / 2])


@pytest.mark.parametrize("category", M.NEW_CATEGORIES)
def test_curved_walks_are_g1_clips_that_turn_the_named_way(solver, category):
    from eval.side_check import judge_side
    from motiongen.core.geometry import canonicalize, heading
    from motiongen.core.profiles import skeleton_profile
    from motiongen.core.skeleton import check_plausible_keypoints, segment_lengths
    from motiongen.data.stats import clip_physics

    side = category.rsplit("_", 1)[1]
    nominal = skeleton_profile("g1").nominal
    for index in (0, 1):
        clip = make_clip(21, index, solver, categories=[category])
        kp = check_plausible_keypoints(clip.keypoints)
        assert 40 <= len(kp) <= 200
        np.testing.assert_allclose(segment_lengths(kp), np.broadcast_to(nominal, (len(kp), 6)), atol=1e-3)
        assert judge_side("turn", kp) == side, (category, index)
        c = canonicalize(kp)[0]
        turned = np.rad2deg(np.unwrap(heading(c))[-3:].mean() - np.unwrap(heading(c))[:3].mean())
        travelled = np.linalg.norm(np.diff(c[:, 0, :2], axis=0), axis=1).sum()
        net = np.linalg.norm(c[-1, 0, :2])
        if "circle" in category:
            assert 320 < abs(turned) < 400 and travelled > 1.8 and net < 0.35, (turned, travelled, net)
        else:
            assert 35 < abs(turned) < 200 and net > 0.5, (turned, net)
        ph = clip_physics(clip.joint_pos, clip.root_pos, clip.root_quat, category)
        assert ph["within_limits"] and ph["max_vel_ratio"] <= 1.0 and ph["min_sole_z"] > -0.006
        assert len(set(clip.texts)) >= 5 and all(side in t for t in clip.texts), clip.texts


def test_feet_do_not_skate_more_than_in_the_straight_walks(solver):
    from motiongen.data.stats import clip_physics

    def slide(cat, index):
        c = make_clip(22, index, solver, categories=[cat])
        return clip_physics(c.joint_pos, c.root_pos, c.root_quat, cat)["max_slide"]

    straight = max(slide("walk_forward", i) for i in range(3))
    curved = max(slide(c, i) for c in M.NEW_CATEGORIES for i in range(2))
    # a curved-walk foot rises before it moves (motions.SWING_LEAD): no stance slide at all, where the straight
    # walks' lift-off frames slide a few millimetres
    assert curved <= straight and curved < 1e-4, (curved, straight)


def test_every_old_clip_is_drawn_scripted_and_described_as_before(solver, monkeypatch):
    from motiongen.data import corpus

    new = set(M.NEW_CATEGORIES)
    draws = [corpus._ClipDraw(0, i).cats for i in range(30)]
    picked = [i for i, d in enumerate(draws) if set(d) & new]
    assert picked == [18, 24]
    assert all("+".join(d) == old for i, (d, old) in enumerate(zip(draws, OLD_DRAWS_SEED0)) if i not in picked)
    indices = list(range(30))
    with_new = make_clips(0, indices, solver)
    monkeypatch.setattr(M, "NEW_CATEGORIES", ())  # the builder as it was: no clip picked for a new category
    without = make_clips(0, indices, solver)
    assert ["+".join(corpus._ClipDraw(0, i).cats) for i in indices] == OLD_DRAWS_SEED0
    replaced = 0
    for a, b in zip(with_new, without):
        if set(a.parts) & new:
            replaced += 1
            continue
        assert a.category == b.category and a.texts == b.texts, a.id
        for name in ("keypoints", "joint_pos", "root_pos", "root_quat"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), (a.id, name)
    assert replaced == 2


def test_curved_walk_texts_read_as_one_step_and_keep_the_old_splits():
    from motiongen.data import texts as TX

    rng = np.random.default_rng(4)
    for cat in M.NEW_CATEGORIES:
        for _ in range(5):
            sc, params = M.CATEGORIES[cat](rng, M.Rest.sample(rng), M.State(), False)
            for t in TX.describe(cat, params, rng):
                assert len(TX.split_steps(t)) == 1, t
    # the "X and Y" verb pairs that keep an older text in one step are the same with or without the new templates
    pairs = TX.single_step_pairs()
    saved = {c: TX.T.pop(c) for c in M.NEW_CATEGORIES}
    try:
        TX.single_step_pairs.cache_clear()
        assert TX.single_step_pairs() == pairs
    finally:
        TX.T.update(saved)
        TX.single_step_pairs.cache_clear()
