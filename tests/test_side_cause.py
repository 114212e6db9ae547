"""eval/side_cause.py: the side diagnostics (corpus labels, MiniLM side probe, teacher-forced side margins)."""
from pathlib import Path

import pytest

from eval.side_cause import swap_sides

ROOT = Path(__file__).resolve().parents[1]


def test_swap_sides():
    assert swap_sides("raise your left arm, then turn right") == "raise your right arm, then turn left"
    assert swap_sides("a left-hand wave") == "a right-hand wave" and swap_sides("squat") == "squat"
    assert swap_sides("bright lights") == "bright lights"


def test_corpus_sides_finds_no_contradiction_in_the_generated_texts(tiny_corpus):
    from eval.side_cause import corpus_sides

    res = corpus_sides(tiny_corpus)["per_family"]
    assert sum(sum(d["clips"].values()) for d in res.values()) >= 8
    assert all(d["texts_contradicting_the_clip"] == 0 and d["judge_disagrees_with_label"] == 0 for d in res.values())
    assert res["turn"]["share_of_texts_naming_a_side"] in (0.0, 1.0)  # every turn text names its side


def test_encoder_probe_reads_the_side_from_the_sentence_embedding(tiny_corpus):
    from eval.side_cause import encoder_stats

    res = encoder_stats(tiny_corpus, folds=3)
    assert 0.4 < res["static_word_embedding_cos_left_right"] < 0.6
    assert all(0.85 < d["sentence_cos_mean"] < 1.0 for d in res["per_family"].values())
    # 80 side texts in the tiny corpus (6,806 in the real one, where it reads 99.7%); no side at all would be 0.5
    assert res["probe"]["cv_accuracy"] > 0.7 and res["probe"]["side_check_commands_accuracy"] > 0.75


@pytest.mark.parametrize("model", ["lm-r0"])
def test_margins_favour_the_stated_side_for_waves(tiny_corpus, tmp_path, model):
    from eval.side_cause import lm_margins

    res = lm_margins(ROOT / "checkpoints" / model, tiny_corpus, tmp_path / "cache", split="train", max_clips=2)
    fams = res["per_family"]
    assert fams and all(d["texts"] > 0 for d in fams.values())
    if "wave" in fams:  # the shipped model's right/left wave tokens under the swapped text are far less likely
        assert fams["wave"]["margin_nats_mean"] > 2 and fams["wave"]["share_positive"] > 0.8
