"""Mirrored training clips (issue 27: sides): `motiongen data combine --mirror-train`."""
import re

import numpy as np
import pytest

from motiongen.data.mirror import mirror_text


@pytest.mark.parametrize("text, mirrored", [
    ("wave your left hand", "wave your right hand"),
    ("Turn right, then step to the LEFT", "Turn left, then step to the RIGHT"),
    ("a person walks in a circle clockwise", "a person walks in a circle counterclockwise"),
    ("revolve counterclockwise", "revolve clockwise"),
    ("the human waves with his right-hand palm, all right", "the human waves with his left-hand palm, all right"),
    ("stand upright and bow", "stand upright and bow"),
    ("stand still right now", "stand still right now"),
])
def test_mirror_text_swaps_the_sides_and_only_them(text, mirrored):
    assert mirror_text(text) == mirrored
    assert mirror_text(mirror_text(text)).lower() == text.lower()


def test_mirror_train_adds_each_train_clip_mirrored_and_leaves_val_and_test(tiny_corpus, tmp_path):
    from motiongen.core.robot import G1Kinematics, load_g1_model
    from motiongen.core.skeleton import mirror_keypoints
    from motiongen.data.real import combine_corpora
    from motiongen.data.schema import load_corpus

    counts = combine_corpora(tiny_corpus, tiny_corpus, tmp_path / "plain")
    mirrored_counts = combine_corpora(tiny_corpus, tiny_corpus, tmp_path / "mirrored", mirror_train=True)
    plain, mirrored = load_corpus(tmp_path / "plain"), load_corpus(tmp_path / "mirrored")
    n = len(plain["train"])
    assert mirrored_counts["train"]["mirrored"] == n and "mirrored" not in counts["train"]
    assert len(mirrored["train"]) == 2 * n
    for split in ("val", "test"):
        assert mirrored[split]["id"] == plain[split]["id"]
    kin = G1Kinematics(load_g1_model())
    sided = 0
    for i in range(0, n, 7):
        a, b = plain["train"][i], mirrored["train"][n + i]
        assert b["id"] == a["id"] + "~mirror" and b["fps"] == a["fps"] and b["source"] == a["source"]
        assert [str(t) for t in b["texts"]] == [mirror_text(str(t)) for t in a["texts"]]
        swap = {"left": "right", "right": "left"}
        assert b["category"] == "".join(swap.get(w, w) for w in re.split(r"(left|right)", a["category"]))
        sided += "left" in a["category"] or "right" in a["category"]
        kp = np.asarray(b["keypoints"])
        np.testing.assert_allclose(kp, mirror_keypoints(np.asarray(a["keypoints"])), atol=1e-6)
        # the mirrored joints and root give the mirrored keypoints by forward kinematics (the scripted clips'
        # keypoints are their FK)
        fk = kin.keypoints(np.asarray(b["joint_pos"]), np.asarray(b["root_pos"]), np.asarray(b["root_quat"]))
        assert np.abs(fk - kp).max() < 2e-3
    assert sided > 0
