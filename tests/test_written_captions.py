"""eval/written_captions.py and eval/data/written_captions.jsonl: the caption set's own check (no template text, real
categories, sides that agree with the words) and the scorer end to end on the shipped checkpoint."""
import json
from pathlib import Path

from eval.side_check import text_side
from eval.written_captions import check_captions, has_typo, load_captions, template_match

ROOT = Path(__file__).resolve().parents[1]


def test_the_caption_set_is_large_labelled_and_not_from_the_templates():
    caps = load_captions()
    assert len(caps) >= 150
    res = check_captions(caps)
    assert not res["unknown_categories"] and not res["bad_sides"] and not res["duplicates"]
    assert res["template_matches"] == {}, res["template_matches"]
    assert sum(has_typo(c["text"]) for c in caps) >= 8
    from motiongen.data.motions import BASE_CATEGORIES

    # every category the shipped models know, and the third round's curved walks and walking turns
    curved = {f"walk_{k}_{s}" for k in ("curve", "circle", "turn") for s in ("left", "right")}
    assert {c["category"] for c in caps} == set(BASE_CATEGORIES) | curved
    for c in caps:
        named = text_side(c["text"])
        if c["side"]:  # the side field is the side word of the text (or its misspelling: "rigth")
            assert named == c["side"] or (named is None and has_typo(c["text"])), c
        if len(c["accept"]) == 1 and c["category"].endswith(("_left", "_left_arm")):
            assert c["side"] == "left", c
        if len(c["accept"]) == 1 and c["category"].endswith(("_right", "_right_arm")):
            assert c["side"] == "right", c
    header = json.loads((ROOT / "eval" / "data" / "written_captions.jsonl").read_text().splitlines()[0])
    assert "never used in training" in header["_header"]


def test_template_match_finds_what_a_template_writes():
    assert template_match("A person waves with the right hand, twice.") == "{subj} waves with the right hand {reps}"
    assert template_match("kick with your left leg") == "kick with your {side} leg"
    assert template_match("the robot turns 135 degrees to the left") is not None
    assert template_match("revolve clockwise") == "revolve clockwise"  # the held-out set counts too
    assert template_match("the human waves with his right hand") is None
    assert template_match("a person does a front kick") is None  # "{side} kick" needs a side word, not any text


def test_a_caption_equal_to_a_corpus_text_is_caught(tiny_corpus):
    from motiongen.data.schema import load_corpus

    text = str(load_corpus(tiny_corpus)["train"]["texts"][0][0])
    res = check_captions([{"text": text.upper() + ".", "category": "stand", "accept": ["stand"], "side": None}],
                         tiny_corpus)
    assert res["equal_to_a_corpus_text"] == [text.upper() + "."]


def test_scorer_on_the_shipped_checkpoint(tiny_corpus, tmp_path):
    from eval.written_captions import main

    caps = tmp_path / "c.jsonl"
    rows = [{"text": "a man waves his rigth hand at a friend", "category": "wave_right", "accept": ["wave_right"],
             "side": "right"},
            {"text": "someone squats down low", "category": "squat", "accept": ["squat"], "side": None},
            {"text": "a person kicks with the left foot really hard", "category": "kick", "accept": ["kick"],
             "side": "left"}]
    caps.write_text("\n".join(json.dumps(r) for r in [{"_header": "test"}] + rows) + "\n")
    res = main(["--lm", str(ROOT / "checkpoints" / "lm-r0"), "--captions", str(caps), "--corpus", str(tiny_corpus),
                "--cache-dir", str(tmp_path / "cache"), "--seeds", "2", "--out", str(tmp_path / "r.json")])
    f = res["followed"]
    assert f["captions"] == 3 and 0.0 <= f["every_seed"] <= f["at_least_one_seed"] <= 1.0
    assert res["category_only"]["at_least_one_seed"] >= f["at_least_one_seed"]
    kick = res["captions"][2]
    assert len(kick["judged"]) == 2 and all(s in ("left", "right", "both", "none") for s in kick["judged_side"])
    assert res["captions"][1]["judged_side"] == [None, None]  # no side named: no side judged
    assert res["captions_with_typos"]["captions"] == 1 and res["captions_naming_a_side"]["captions"] == 2
    assert json.loads((tmp_path / "r.json").read_text())["seeds"] == 2
