"""eval/side_check.py: the kinematic side judge on scripted G1 clips (and their mirror images), the outcome
bookkeeping, and the check end to end on the shipped checkpoint."""
from pathlib import Path

import numpy as np
import pytest

from eval.side_check import COMMANDS, commands, judge_side, outcome, tally, text_side
from motiongen.core.skeleton import KEYPOINT_NAMES


@pytest.fixture(scope="module")
def solver():
    from motiongen.data.corpus import Solver

    return Solver()


def _clip(solver, category, index):
    from motiongen.data.corpus import make_clip

    return make_clip(5, index, solver, categories=[category])


def mirror(kp):
    """The left-right mirror image of a motion: y negated, left and right keypoints swapped."""
    kp = np.array(kp, dtype=np.float64)
    kp[..., 1] *= -1
    swap = [KEYPOINT_NAMES.index(n.replace("left", "@").replace("right", "left").replace("@", "right"))
            for n in KEYPOINT_NAMES]
    return kp[:, swap]


@pytest.mark.parametrize("family,category,side", [
    ("turn", "turn_left", "left"), ("turn", "turn_right", "right"), ("wave", "wave_left", "left"),
    ("wave", "wave_both", "both"), ("raise", "raise_right_arm", "right"), ("side_step", "side_step_left", "left"),
    ("side_step", "side_step_right", "right"), ("kick", "kick", None), ("lunge", "lunge", None)])
def test_the_judge_reads_the_scripted_side_and_flips_with_the_mirror_image(solver, family, category, side):
    for index in (0, 1):
        clip = _clip(solver, category, index)
        want = side or {text_side(t) for t in clip.texts if text_side(t)}.pop()  # kick, lunge: the texts' side
        assert judge_side(family, clip.keypoints) == want, (category, index)
        flipped = {"left": "right", "right": "left"}.get(want, want)
        assert judge_side(family, mirror(clip.keypoints)) == flipped, (category, index)


def test_standing_still_is_not_any_action(solver):
    stand = _clip(solver, "stand", 0).keypoints
    for family in COMMANDS:
        assert judge_side(family, stand) == "none", family


def test_outcomes_and_tally():
    assert [outcome("left", j) for j in ("left", "right", "both", "none")] == ["stated", "other", "both", "not_done"]
    t = tally([("turn", "stated"), ("turn", "other"), ("kick", "not_done")])
    assert t["per_family"]["turn"] == {"stated": 1, "other": 1, "both": 0, "not_done": 0, "n": 2, "stated_rate": 0.5}
    assert t["total"]["n"] == 3 and t["total"]["stated"] == 1
    cmds = commands(["kick"])
    assert len(cmds) == 2 * len(COMMANDS["kick"]) and {s for _, s, _ in cmds} == {"left", "right"}
    assert all(text_side(t) == s for _, s, t in commands())
    assert text_side("a left-hand wave") == "left" and text_side("squat") is None and text_side("left and right") == "both"


def test_validate_corpus_is_right_on_the_corpus_clips(tiny_corpus):
    from eval.side_check import validate_corpus

    res = validate_corpus(tiny_corpus, split="train")
    assert res["clips"] >= 8 and res["accuracy"] == 1.0, res["misses"]


def test_side_check_on_the_shipped_checkpoint(tmp_path):
    import json

    from eval.side_check import main

    out = tmp_path / "s.json"
    res = main(["--lm", str(Path(__file__).resolve().parents[1] / "checkpoints" / "lm-r0"), "--seeds", "1", "--families", "wave", "--out", str(out)])
    fam = res["per_family"]["wave"]
    assert fam["n"] == 2 * len(COMMANDS["wave"]) == sum(fam[o] for o in ("stated", "other", "both", "not_done"))
    assert fam["stated"] >= fam["n"] - 2  # lm-r0 waves with the hand it is told (49 of 50 in the committed run)
    assert json.loads(out.read_text())["commands"][0]["text"] == "wave your left hand"


def test_texts_from_a_corpus_split_are_commands_with_their_side(tiny_corpus):
    """--texts-from: the corpus's own side clips give (family, side, text) commands, the side read from the text
    (the val split chooses --side-guidance; COMMANDS stay held out)."""
    from eval.side_check import corpus_commands

    cmds = corpus_commands(tiny_corpus, split="train")
    assert cmds and all(fam in COMMANDS and side in ("left", "right") and text_side(t) == side for fam, side, t in cmds)


def test_side_guidance_is_chosen_on_val_texts_and_written(tiny_corpus, tmp_path):
    """--select-side-guidance runs each weight on the val texts, picks by stated - other, writes it; on the check's
    own commands or the test split it is refused."""
    import json
    import shutil

    from eval.side_check import main
    from motiongen.core.errors import MotionGenError

    root = Path(__file__).resolve().parents[1]
    lm = tmp_path / "lm"
    shutil.copytree(root / "checkpoints" / "lm-r0", lm)
    # (the tiny corpus's train split: its val split is too small to hold side clips)
    res = main(["--lm", str(lm), "--texts-from", str(tiny_corpus), "--split", "train", "--seeds", "1", "--families",
                "wave", "turn", "--select-side-guidance", "0", "2", "--write"])
    assert [g["side_guidance"] for g in res["grid"]] == [0.0, 2.0]
    best = max(res["grid"], key=lambda g: (g["stated"] - g["other"], -g["side_guidance"]))
    assert res["chosen_side_guidance"] == best["side_guidance"]
    assert json.loads((lm / "motiongen.json").read_text())["generation"]["side_guidance"] == best["side_guidance"]
    with pytest.raises(MotionGenError, match="held-out"):
        main(["--lm", str(lm), "--seeds", "1", "--select-side-guidance", "0", "2"])
