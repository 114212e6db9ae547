"""Five-part VQ-VAE tokenizer: shapes, invariance, round trip, checkpoints, resume, bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import Placement, apply_placement, canonicalize, rot_z
from motiongen.core.skeleton import NUM_PARTS
from tokenizer_vqvae import MotionVQVAE, VQVAEConfig
from tokenizer_vqvae.features import FEATURE_DIM, features_to_keypoints, keypoints_to_features
from tokenizer_vqvae.synthetic import synthetic_clips, synthetic_corpus
from tokenizer_vqvae.train import load_config, train

TINY = "configs/vqvae_tiny.yaml"


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return synthetic_corpus(tmp_path_factory.mktemp("corpus") / "corpus", n_train=16, n_val=4, n_test=4, seed=3)


@pytest.fixture(scope="module")
def trained(corpus, tmp_path_factory):
    """A tiny tokenizer trained for a few steps, in-process; returns (run dir, config)."""
    torch.manual_seed(0)
    cfg = load_config(TINY)
    out = tmp_path_factory.mktemp("run") / "vq"
    cfg["train"].update(corpus=str(corpus), output_dir=str(out), max_steps=60, eval_every=30, save_every=30)
    train(cfg, command="pytest", progress=False)
    return out, cfg


@pytest.fixture(scope="module")
def vq(trained):
    return MotionVQVAE.from_pretrained(trained[0] / "last")


@pytest.fixture(scope="module")
def clips():
    return synthetic_clips(4, seed=11, min_len=41, max_len=70)


def moved(kp, dx=3.0, dy=-2.0, yaw=np.pi / 2):
    """Rotate about z by `yaw` (about the world origin), then shift by (dx, dy)."""
    return (kp.astype(np.float64) @ rot_z(yaw).T + np.array([dx, dy, 0.0])).astype(np.float32)


def test_features_invert_exactly(clips):
    canon, _ = canonicalize(clips[0])
    f = keypoints_to_features(torch.from_numpy(canon.astype(np.float64)))
    assert f.shape == (len(canon), FEATURE_DIM)
    back = features_to_keypoints(f).numpy()
    np.testing.assert_allclose(back, canon, atol=1e-9)


def test_shapes_and_padding(vq, clips):
    for T in (41, 42, 44, 4, 1):
        kp = clips[0][:T]
        tokens = vq.encode(kp)
        L = -(-T // 4)
        assert tokens.shape == (L, NUM_PARTS) and tokens.dtype == np.int64
        assert tokens.min() >= 0 and tokens.max() < vq.code_num
        out = vq.decode(tokens)
        assert out.shape == (4 * L, 15, 3) and out.dtype == np.float32
    # batched calls equal single calls, in order, including mixed lengths
    batch = vq.encode_batch(clips)
    for kp, tok in zip(clips, batch):
        np.testing.assert_array_equal(tok, vq.encode(kp))
    decoded = vq.decode_batch(batch)
    for tok, d in zip(batch, decoded):
        np.testing.assert_allclose(d, vq.decode(tok), atol=1e-6)


def test_invariance_to_placement(vq, clips):
    for kp in clips:
        tok, pl = vq.encode(kp, return_placement=True)
        tok2, pl2 = vq.encode(moved(kp), return_placement=True)
        np.testing.assert_array_equal(tok, tok2)
        # decoding in each world frame gives the same motion, moved the same way
        np.testing.assert_allclose(vq.decode(tok2, pl2), moved(vq.decode(tok, pl)), atol=1e-4)
        # kept in float64, the moved motion carries no extra rounding and the tokens match exactly too
        moved64 = kp.astype(np.float64) @ rot_z(np.pi / 2).T + np.array([3.0, -2.0, 0.0])
        np.testing.assert_array_equal(tok, vq.encode(moved64))
    assert pl2.yaw == pytest.approx(np.arctan2(np.sin(pl.yaw + np.pi / 2), np.cos(pl.yaw + np.pi / 2)), abs=1e-5)


def test_decode_placement_and_canonical(vq, clips):
    kp = clips[1]
    tok, pl = vq.encode(kp, return_placement=True)
    canon = vq.decode(tok)
    assert np.abs(canon[0, 0, :2]).max() < 1e-6  # canonical: frame 0 pelvis at x = y = 0
    np.testing.assert_allclose(vq.decode(tok, pl), apply_placement(canon, pl), atol=1e-5)
    assert isinstance(pl, Placement)


def window_error_mm(vq, clips, frames=32):
    """Mean canonical round-trip error over the first `frames` frames of each clip (no long-horizon drift)."""
    errs = []
    for c in clips:
        w, _ = canonicalize(c[:frames])
        errs.append(np.linalg.norm(vq.decode(vq.encode(w))[:frames] - w, axis=-1).mean())
    return 1000 * float(np.mean(errs))


def test_round_trip_improves_with_training(trained, vq, corpus):
    from tokenizer_vqvae.data import load_split_keypoints

    out, cfg = trained
    clips = load_split_keypoints(corpus, "train")
    torch.manual_seed(0)
    fresh = MotionVQVAE(VQVAEConfig.from_dict(cfg["model"]))
    fresh.model.feat_std.copy_(vq.model.feat_std)
    fresh.model.feat_mean.copy_(vq.model.feat_mean)
    before, after = window_error_mm(fresh, clips), window_error_mm(vq, clips)
    assert after < 0.85 * before, (before, after)
    rec = vq.reconstruct(clips[0])
    assert rec.shape == clips[0].shape and np.isfinite(rec).all()
    # the world placement is restored: the reconstructed first pelvis is where the original was
    assert np.linalg.norm(rec[0, 0, :2] - clips[0][0, 0, :2]) < 1e-4
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    losses = [r["recon"] for r in log if "recon" in r]
    assert losses[-1] < losses[0]
    assert any("val" in r for r in log)


def test_checkpoint_files_and_reload(trained, vq, clips):
    out, _ = trained
    for name in ("config.json", "model.safetensors", "MANIFEST.json", "optimizer.safetensors", "trainer_state.json"):
        assert (out / "last" / name).is_file()
    assert (out / "best" / "model.safetensors").is_file()
    manifest = json.loads((out / "last" / "MANIFEST.json").read_text())
    assert {"command", "config", "seed", "git_commit", "metrics"} <= set(manifest)
    again = MotionVQVAE.from_pretrained(out / "last")
    np.testing.assert_array_equal(again.encode(clips[0]), vq.encode(clips[0]))


def test_save_pretrained_round_trip(vq, clips, tmp_path):
    from safetensors import safe_open

    vq.save_pretrained(tmp_path / "ck", manifest={"note": "test"})
    with safe_open(str(tmp_path / "ck" / "model.safetensors"), "pt") as f:
        assert not any(k.endswith(".code_sum") for k in f.keys())  # inference export drops EMA statistics
    again = MotionVQVAE.from_pretrained(tmp_path / "ck")
    np.testing.assert_array_equal(again.encode(clips[2]), vq.encode(clips[2]))
    np.testing.assert_allclose(again.decode(vq.encode(clips[2])), vq.decode(vq.encode(clips[2])), atol=1e-6)
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())  # no temp folders left behind


def test_export_keeps_manifest(trained, tmp_path):
    from tokenizer_vqvae.export import export

    out = export(trained[0] / "best", tmp_path / "shipped")
    manifest = json.loads((out / "MANIFEST.json").read_text())
    assert manifest["command"] == "pytest" and "git_commit" in manifest and "seed" in manifest
    MotionVQVAE.from_pretrained(out)


def test_resume_continues_from_last(trained):
    out, cfg = trained
    cfg = json.loads(json.dumps(cfg))
    cfg["train"]["max_steps"] = 65
    train(cfg, progress=False)
    state = json.loads((out / "last" / "trainer_state.json").read_text())
    assert state["step"] == 65
    cfg["model"]["code_dim"] = 8  # a different model must not silently load the old weights
    with pytest.raises(MotionGenError, match="different model config"):
        train(cfg, progress=False)


def test_pose_tokens(vq):
    from motiongen.core.robot import stand_keypoints

    pose = stand_keypoints()
    tok = vq.pose_tokens(pose)
    assert tok.shape == (1, NUM_PARTS)
    np.testing.assert_array_equal(tok, vq.encode(np.repeat(pose[None], 4, 0)))
    np.testing.assert_array_equal(tok, vq.pose_tokens(np.repeat(pose[None], 4, 0)))
    with pytest.raises(MotionGenError, match="pose"):
        vq.pose_tokens(np.zeros((3, 15, 3)))


def test_bad_inputs_rejected(vq, clips, tmp_path):
    kp = clips[0].copy()
    kp[3, 2, 1] = np.nan
    with pytest.raises(MotionGenError, match="NaN"):
        vq.encode(kp)
    with pytest.raises(MotionGenError, match="shape"):
        vq.encode(np.zeros((10, 14, 3)))
    with pytest.raises(MotionGenError, match="shape"):
        vq.encode(np.zeros((15, 3)))
    with pytest.raises(MotionGenError, match="at least 1"):
        vq.encode(np.zeros((0, 15, 3)))
    with pytest.raises(MotionGenError, match="code indices"):
        vq.decode(np.full((3, 5), vq.code_num))
    with pytest.raises(MotionGenError, match="shape"):
        vq.decode(np.zeros((3, 4), dtype=np.int64))
    with pytest.raises(MotionGenError, match="integers"):
        vq.decode(np.full((2, 5), 0.5))
    with pytest.raises(MotionGenError, match="not found"):
        MotionVQVAE.from_pretrained(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(MotionGenError, match="not a VQ-VAE checkpoint"):
        MotionVQVAE.from_pretrained(tmp_path / "empty")


def test_mismatched_checkpoint_rejected(trained, rejects_config_edits):
    rejects_config_edits(MotionVQVAE.from_pretrained, trained[0] / "last", [
        (lambda meta: meta["config"].update(code_dim=meta["config"]["code_dim"] + 1), "do not match"),
        (lambda meta: meta.update(model_type="something-else"), "expected 'motiongen-vqvae'"),
    ])


def test_cli_help():
    r = subprocess.run([sys.executable, "-m", "motiongen.apps.cli", "train-vqvae", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--config" in r.stdout


def test_split_keypoints_by_source(tiny_corpus):
    from tokenizer_vqvae.data import load_split_keypoints

    every = load_split_keypoints(tiny_corpus, "test")
    scripted = load_split_keypoints(tiny_corpus, "test", source="scripted")
    assert len(scripted) == len(every) and all(np.array_equal(a, b) for a, b in zip(every, scripted))
    with pytest.raises(MotionGenError, match="no clips of source 'bvh'"):
        load_split_keypoints(tiny_corpus, "test", source="bvh")


def test_init_from_starts_a_new_run_with_the_weights(trained, corpus, tmp_path):
    """train.init_from: a new run (fresh optimizer and schedule) from a checkpoint's weights; a different model
    config is refused."""
    from safetensors.torch import load_file

    out, cfg = trained
    cfg = json.loads(json.dumps(cfg))
    cfg["train"].update(output_dir=str(tmp_path / "again"), init_from=str(out / "best"), max_steps=2, lr=0.0,
                        warmup_steps=1, eval_every=2, save_every=2)
    train(cfg, progress=False)
    src, new = load_file(str(out / "best" / "model.safetensors")), load_file(str(tmp_path / "again" / "last" /
                                                                                  "model.safetensors"))
    assert json.loads((tmp_path / "again" / "last" / "trainer_state.json").read_text())["step"] == 2
    # at learning rate 0 only the EMA codebooks move: every other weight is the source's
    same = [k for k in src if not k.startswith("quantizers.")]
    assert same and all(torch.equal(src[k], new[k]) for k in same)
    cfg["train"].update(output_dir=str(tmp_path / "bad"))
    cfg["model"]["code_dim"] = cfg["model"]["code_dim"] + 1
    with pytest.raises(MotionGenError, match="init_from .* model config differs"):
        train(cfg, progress=False)
