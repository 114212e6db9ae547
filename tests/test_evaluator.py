"""Text-motion evaluator: features, encoder masking, contrastive loss, training, checkpoint round trip."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from eval.evaluator import (
    FEATURE_DIM,
    Evaluator,
    EvaluatorConfig,
    TextMotionModel,
    motion_features,
)
from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import Placement, apply_placement

REPO = Path(__file__).resolve().parents[1]


def _corpus_motions(path, split="train", n=8):
    from motiongen.data.schema import load_corpus

    dd = load_corpus(path)
    return [np.asarray(k, dtype=np.float32) for k in dd[split]["keypoints"][:n]], dd


def _tiny_model(seed=0):
    torch.manual_seed(seed)
    return TextMotionModel(EvaluatorConfig(motion_width=16, motion_hidden=16, text_hidden=32, dropout=0.0))


# --------------------------------------------------------------------------------------------------
# features


def test_features_shape_and_placement_invariance(tiny_corpus):
    motions, _ = _corpus_motions(tiny_corpus, n=3)
    for kp in motions:
        f = motion_features(kp)
        assert f.shape == (len(kp), FEATURE_DIM) and f.dtype == np.float32
        # The same motion elsewhere on the floor, facing elsewhere, has the same features.
        moved = apply_placement(kp, Placement(1.7, -2.3, 2.1))
        np.testing.assert_allclose(motion_features(moved), f, atol=2e-4)


def test_features_see_direction_and_side(tiny_corpus):
    motions, _ = _corpus_motions(tiny_corpus, n=1)
    kp = motions[0]
    # Mirroring left/right (y -> -y) changes the features: side is visible to the encoder.
    mirrored = kp.copy()
    mirrored[..., 1] *= -1
    assert not np.allclose(motion_features(mirrored), motion_features(kp), atol=1e-3)
    # Sliding 1 m across the floor over the clip shows up in the path features (pelvis x, y, last frame).
    walk = kp.copy()
    walk[..., 0] += np.linspace(0, 1.0, len(kp))[:, None]
    f0, f1 = motion_features(kp), motion_features(walk)
    px = 42 + 42 + 1 + 3 + 1  # index of the pelvis path (x, y) in the feature layout
    assert np.linalg.norm(f1[-1, px:px + 2] - f0[-1, px:px + 2]) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("bad, msg", [
    (np.zeros((10, 14, 3)), "expected shape"),
    (np.zeros((1, 15, 3)), "at least 2"),
    (np.full((5, 15, 3), np.nan), "NaN"),
])
def test_features_reject_bad_input(bad, msg):
    with pytest.raises(MotionGenError, match=msg):
        motion_features(bad)


# --------------------------------------------------------------------------------------------------
# model


def test_padding_does_not_change_embeddings(tiny_corpus):
    motions, _ = _corpus_motions(tiny_corpus, n=6)
    lengths = {len(m) for m in motions}
    assert len(lengths) > 1, "need clips of different lengths"
    ev = Evaluator(_tiny_model())
    batched = ev.embed_motions(motions)
    single = np.concatenate([ev.embed_motions([m]) for m in motions])
    np.testing.assert_allclose(batched, single, atol=1e-5)
    assert batched.shape == (6, 512)
    np.testing.assert_allclose(np.linalg.norm(batched, axis=1), ev.cfg.embed_scale, rtol=1e-5)


def test_contrastive_loss_matches_hand_value():
    model = _tiny_model()
    with torch.no_grad():
        model.logit_scale.fill_(math.log(2.0))
    B, s = 4, model.cfg.embed_scale
    z = torch.eye(B, 512) * s  # matched pairs identical, all others orthogonal: cos 1 vs 0
    loss = model.contrastive_loss(z, z)
    # each row: logits 2 (own pair, cos 1 x scale 2) and 0 (three others): -log(e^2 / (e^2 + 3))
    assert float(loss.detach()) == pytest.approx(-math.log(math.exp(2) / (math.exp(2) + 3)), rel=1e-5)
    # Rows 0 and 1 have the same text string: their cross pair is no negative, leaving 2 negatives.
    same = torch.zeros(B, B, dtype=torch.bool)
    same[0, 1] = same[1, 0] = True
    same |= torch.eye(B, dtype=torch.bool)
    loss2 = model.contrastive_loss(z, z, same)
    want = (2 * -math.log(math.exp(2) / (math.exp(2) + 2)) + 2 * -math.log(math.exp(2) / (math.exp(2) + 3))) / 4
    assert float(loss2.detach()) == pytest.approx(want, rel=1e-5)


def test_embed_rejects_bad_input():
    ev = Evaluator(_tiny_model())
    with pytest.raises(MotionGenError, match="motion 1"):
        ev.embed_motions([np.zeros((8, 15, 3)), np.zeros((8, 15, 2))])
    with pytest.raises(MotionGenError, match="one motion"):
        ev.embed_motions(np.zeros((8, 15, 3)))
    with pytest.raises(MotionGenError, match="empty"):
        ev.embed_texts(["walk", "  "])
    with pytest.raises(MotionGenError, match="single string"):
        ev.embed_texts("walk forward")


# --------------------------------------------------------------------------------------------------
# training + checkpoint


@pytest.fixture(scope="module")
def trained(tiny_corpus, tmp_path_factory):
    from eval.train_evaluator import load_config, train

    root = tmp_path_factory.mktemp("evaluator")
    cfg = load_config(REPO / "configs/evaluator_tiny.yaml",
                      [f"train.corpus={tiny_corpus}", f"train.export_dir={root / 'ckpt'}",
                       f"train.output_dir={root / 'work'}", "train.max_epochs=4", "train.patience=10"])
    manifest = train(cfg, command="test", progress=False)
    return root, cfg, manifest


def test_training_writes_checkpoint_with_manifest(trained):
    root, cfg, manifest = trained
    ckpt = root / "ckpt"
    assert {p.name for p in ckpt.iterdir()} >= {"config.json", "model.safetensors", "MANIFEST.json"}
    on_disk = json.loads((ckpt / "MANIFEST.json").read_text())
    for key in ("command", "config", "seed", "git_commit", "metrics", "history", "timing_s"):
        assert key in on_disk
    assert on_disk["splits"] == {"train": 72, "val": 9, "test": 9}
    real = on_disk["metrics"]["real_test"]
    assert 0.0 <= real["top1"] <= real["top2"] <= real["top3"] <= 1.0
    assert real["repeats"] == cfg["train"]["final_repeats"]
    # FID(real test, real train) recomputed from the saved model with scipy's matrix square root (the Frechet
    # distance of the two Gaussian fits, written out here rather than through eval.metrics).
    from scipy import linalg

    from eval.data import load_split
    from motiongen.data.schema import load_corpus

    ev = Evaluator.from_pretrained(ckpt)
    dd = load_corpus(cfg["train"]["corpus"])
    a, b = (ev.embed_features(load_split(dd[s], None, False, s)["features"]).astype(np.float64)
            for s in ("test", "train"))
    mu_a, mu_b, ca, cb = a.mean(0), b.mean(0), np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    fid = ((mu_a - mu_b) ** 2).sum() + np.trace(ca + cb - 2 * linalg.sqrtm(ca @ cb).real)
    assert real["fid"] == pytest.approx(fid, rel=1e-3, abs=1e-3) and real["fid"] > 0
    # Training fits the train split: the contrastive loss falls over the epochs.
    losses = [h["loss"] for h in on_disk["history"]]
    assert len(losses) == 4 and losses[-1] < losses[0]
    # The MiniLM cache was written next to the resume state.
    assert (root / "work" / "minilm_cache.safetensors").is_file()
    assert (root / "work" / "last" / "state.json").is_file()


def test_from_pretrained_round_trip(trained, tiny_corpus):
    root, _, _ = trained
    ev = Evaluator.from_pretrained(root / "ckpt")
    motions, dd = _corpus_motions(tiny_corpus, "test", n=5)
    texts = [str(t[0]) for t in dd["test"]["texts"][:5]]
    m1, t1 = ev.embed_motions(motions), ev.embed_texts(texts)
    assert m1.shape == (5, 512) and t1.shape == (5, 512)
    ev2 = Evaluator.from_pretrained(root / "ckpt")
    np.testing.assert_array_equal(ev2.embed_motions(motions), m1)
    np.testing.assert_allclose(ev2.embed_texts(texts), t1, atol=1e-6)
    # The shipped text head works on MiniLM output computed on the fly == the cached embeddings path.
    from eval.evaluator import sentence_embedder

    np.testing.assert_allclose(ev.embed_sentence_embeddings(sentence_embedder().encode(texts)), t1, atol=1e-6)


def test_resume_continues_from_last_epoch(trained):
    from eval.train_evaluator import train

    root, cfg, manifest = trained
    cfg = json.loads(json.dumps(cfg))
    again = train(cfg, command="test", progress=False)  # all epochs done: nothing retrained
    assert [h["epoch"] for h in again["history"]] == [h["epoch"] for h in manifest["history"]]
    assert again["best_epoch"] == manifest["best_epoch"]


def test_resume_with_another_model_config_is_an_error(trained):
    """The resume rule: a resume state of another model is an error naming its folder, never a silent fresh start."""
    import re

    from eval.train_evaluator import train

    root, cfg, _ = trained
    cfg = json.loads(json.dumps(cfg))
    cfg["model"]["motion_width"] = 48
    with pytest.raises(MotionGenError, match=re.escape(f"{root / 'work' / 'last'}: checkpoint was trained with a "
                                                       "different model config (motion_width: 32 -> 48)")):
        train(cfg, command="test", progress=False)


def test_from_pretrained_errors(trained, tmp_path, rejects_config_edits):
    root, _, _ = trained
    with pytest.raises(MotionGenError, match="not found"):
        Evaluator.from_pretrained(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MotionGenError, match="config.json missing"):
        Evaluator.from_pretrained(tmp_path / "empty")
    rejects_config_edits(Evaluator.from_pretrained, root / "ckpt", [
        (lambda raw: raw["config"].update(motion_width=48), "do not match"),
        (lambda raw: raw.update(model_type="something-else"), "model_type"),
    ])


def test_config_errors(tmp_path):
    from eval.train_evaluator import load_config

    with pytest.raises(MotionGenError, match="not found"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(MotionGenError, match="section.key=value"):
        load_config(REPO / "configs/evaluator_tiny.yaml", ["lr=3"])
    with pytest.raises(MotionGenError, match="train: unknown keys learning_rate"):
        load_config(REPO / "configs/evaluator_tiny.yaml", ["train.learning_rate=3"])
    with pytest.raises(MotionGenError, match="unknown keys"):
        load_config(REPO / "configs/evaluator_tiny.yaml", ["model.width=3"])
    cfg = load_config(REPO / "configs/evaluator.yaml")
    assert cfg["model"]["embed_dim"] == 512 and cfg["train"]["export_dir"] == "checkpoints/evaluator"


def test_cli_help():
    out = subprocess.run([sys.executable, "-m", "motiongen.apps.cli", "train-evaluator", "--help"], capture_output=True,
                         text=True, cwd=REPO, timeout=120)
    assert out.returncode == 0 and "--config" in out.stdout
    out = subprocess.run([sys.executable, "-m", "motiongen.apps.cli", "train-evaluator", "--config", "nope.yaml"],
                         capture_output=True, text=True, cwd=REPO, timeout=120)
    assert out.returncode == 2 and "config file not found" in out.stderr and "Traceback" not in out.stderr
