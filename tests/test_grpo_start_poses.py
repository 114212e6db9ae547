"""GRPO prompts with start poses from anywhere in clips (`start_pose: any_frame`, issue 14), and mu / sigma of the
normalised smoothness reward measured on the corpus (`python -m rewards.smooth_stats`)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


@pytest.fixture(scope="module")
def split(tiny_corpus):
    from motiongen.data.schema import load_corpus

    return load_corpus(tiny_corpus)["train"]


@pytest.fixture(scope="module")
def vq():
    from tokenizer_vqvae import MotionVQVAE

    return MotionVQVAE.from_pretrained(REPO / "checkpoints/vqvae")


def _prompts(split, vq, seed=0, n=40, **kw):
    from motiongen.grpo import config as g, prompts as gp

    margs = g.MotionArgs(model="unused", corpus="unused", n_prompts=n, **kw)
    return gp.build_prompts(margs, vq, split, np.random.default_rng(seed), seed=seed)


ANY = {"start_pose": "any_frame",
       "pose_sources": {"first_frame": 0.1, "other_last_frame": 0.1, "stand": 0.1, "any_frame": 0.7}}


def _same_up_to_a_turn(a, b, atol=1e-4):
    """a and b (K, 3) are one point set moved by a turn about z and a shift in x, y: equal pairwise distances and
    equal heights."""
    d = lambda x: np.linalg.norm(x[:, None] - x[None], axis=-1)  # noqa: E731
    return np.allclose(d(a), d(b), atol=atol) and np.allclose(a[:, 2], b[:, 2], atol=atol)


def test_any_frame_prompts_start_from_the_drawn_frame(split, vq):
    from motiongen.grpo import config as g, prompts as gp, trainer as gt
    from motiongen.lm.start_poses import source_frame

    rows, gts = _prompts(split, vq, **ANY)
    kps = [np.asarray(k, np.float32) for k in split["keypoints"]]
    lengths = [len(k) for k in kps]
    anyf = [r for r in rows if r["pose_source"] == "any_frame"]
    assert len(anyf) >= 20 and {r["pose_source"] for r in rows} <= set(gp.POSE_SOURCES)
    interior = [r for r in anyf if 0 < r["source_frame"] < lengths[r["source_clip"]] - 1]
    assert len(interior) >= 0.8 * len(anyf)  # not only first and last frames
    assert len({r["source_frame"] for r in anyf}) >= 0.8 * len(anyf)
    for r in rows:
        pose = np.asarray(r["pose"], np.float32).reshape(15, 3)
        j, f = r["source_clip"], r["source_frame"]
        assert np.allclose(pose[0, :2], 0, atol=1e-6)  # canonical: pelvis at the origin
        if r["pose_source"] == "stand":
            assert (j, f) == (-1, -1)
            continue
        # the pose slot holds the corpus frame at the drawn index (moved and turned only)
        assert _same_up_to_a_turn(pose, kps[j][f])
        if r["pose_source"] == "first_frame":
            assert (j, f) == (r["clip"], 0)
        elif r["pose_source"] == "other_last_frame":
            assert f == lengths[j] - 1
        else:
            assert j != r["clip"] and (j, f) == source_frame(lengths, r["clip"], 0, 0, g.ANY_FRAME_STREAM)
            # the SFT reward's ground truth: a transition from that pose (whole 4-frame steps), then the clip
            gt, clip = gts[r["gt_index"]], kps[r["clip"]]
            n = len(gt) - len(clip)
            assert n % 4 == 0 and 8 <= n <= 24
            assert np.linalg.norm(gt[0] - pose, axis=-1).max() < 2e-3
            disp = lambda x: np.linalg.norm(x - x[:1], axis=-1)  # noqa: E731  (moves from the first frame)
            assert np.allclose(disp(gt[n:]), disp(clip), atol=1e-4)
    # the prompt of an any-frame row is written from its start pose's tokens
    r = anyf[0]
    tokens = vq.pose_tokens(np.asarray(r["pose"], np.float32).reshape(15, 3))[0]
    from motiongen.lm.prompt import pose_string
    from motiongen.lm.vocab import MOTION, POSE

    assert r["prompt"].endswith(f"{POSE} {pose_string(tokens)} {MOTION}")


def test_any_frame_prompts_are_seeded(split, vq):
    a_rows, a_gts = _prompts(split, vq, seed=3, n=24, **ANY)
    b_rows, b_gts = _prompts(split, vq, seed=3, n=24, **ANY)
    assert a_rows == b_rows and all(np.array_equal(x, y) for x, y in zip(a_gts, b_gts))
    c_rows, _ = _prompts(split, vq, seed=4, n=24, **ANY)
    src = lambda rows: [(r["clip"], r["source_clip"], r["source_frame"]) for r in rows]  # noqa: E731
    assert src(a_rows) != src(c_rows)


def test_first_last_prompts_use_only_first_and_last_frames(split, vq):
    rows, gts = _prompts(split, vq)
    assert {r["pose_source"] for r in rows} == {"first_frame", "other_last_frame", "stand"}
    for r, gt in zip(rows, gts):
        if r["pose_source"] != "stand":
            assert r["source_frame"] in (0, len(split[r["source_clip"]]["keypoints"]) - 1)
        assert len(gt) == len(split[r["clip"]]["keypoints"])  # the clip itself, no transition


def test_the_sft_draws_its_start_frames_with_the_same_function(tiny_corpus, tmp_path):
    from motiongen.lm.start_poses import SFT_STREAM, source_frame, transition_set

    ts = transition_set(tiny_corpus, REPO / "checkpoints/vqvae", tmp_path / "c", "train", 4, 2, progress=False)
    from motiongen.data.schema import load_corpus

    lengths = [len(k) for k in load_corpus(tiny_corpus)["train"].select(range(4))["keypoints"]]
    assert [[tuple(ts.source[i, v]) for v in range(2)] for i in range(4)] == \
        [[source_frame(lengths, i, v, 0, SFT_STREAM) for v in range(2)] for i in range(4)]


def test_start_pose_config_is_checked():
    from motiongen.grpo import config as g
    from motiongen.core.errors import MotionGenError

    with pytest.raises(MotionGenError, match="start_pose must be one of"):
        g.MotionArgs(model="m", corpus="c", start_pose="middle")
    with pytest.raises(MotionGenError, match="any_frame needs start_pose: any_frame"):
        g.MotionArgs(model="m", corpus="c", pose_sources=ANY["pose_sources"])
    with pytest.raises(MotionGenError, match="first_frame, other_last_frame, stand, any_frame"):
        g.MotionArgs(model="m", corpus="c", start_pose="any_frame")  # the default fractions have no any_frame share
    with pytest.raises(MotionGenError, match=">= 0"):
        g.MotionArgs(model="m", corpus="c", pose_sources={"first_frame": -1, "other_last_frame": 1, "stand": 1})


def test_grpo_lm2_config(tmp_path):
    """configs/grpo_lm2.yaml loads, starts from the round-2 pose-aware SFT with any-frame starts, and its R+ mu and
    sigma are the ones measured on the corpus (eval/results/smooth_stats.json)."""
    from motiongen.grpo import config as g

    margs, reward_cfg, args = g.parse_config(g.load_config(str(REPO / "configs/grpo_lm2.yaml"),
                                                           [f"output_dir={tmp_path}"]))
    assert (margs.model, margs.corpus, margs.start_pose) == ("checkpoints/lm2-pose-sft", "data/corpus2", "any_frame")
    measured = json.loads((REPO / "eval/results/smooth_stats.json").read_text())
    assert measured["split"] == "train" and measured["n_clips"] == 5120
    assert reward_cfg.smooth_variant == "normalized"
    assert (reward_cfg.mu, reward_cfg.sigma) == (round(measured["mu"], 6), round(measured["sigma"], 6))


def _smooth(kp):
    kp = np.asarray(kp, np.float64)
    return np.linalg.norm(np.diff(kp, axis=0).reshape(len(kp) - 1, -1), axis=1).mean()


def test_smooth_stats_on_the_tiny_corpus(tiny_corpus, tmp_path):
    import datasets

    out = tmp_path / "stats.json"
    r = subprocess.run([sys.executable, "-m", "rewards.smooth_stats", "--corpus", str(tiny_corpus), "--out", str(out)],
                       capture_output=True, text=True, cwd=REPO, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(out.read_text())
    train = datasets.load_from_disk(str(tiny_corpus))["train"].with_format("numpy")
    s = np.array([_smooth(k) for k in train["keypoints"]])
    assert got["n_clips"] == len(train) == len(s) > 50
    assert got["mu"] == pytest.approx(s.mean(), rel=1e-12) and got["sigma"] == pytest.approx(s.std(), rel=1e-12)
    assert got["corpus"] == str(tiny_corpus) and got["split"] == "train"
    assert got["command"].startswith("python -m rewards.smooth_stats --corpus")
    val = datasets.load_from_disk(str(tiny_corpus))["val"].with_format("numpy")
    from rewards.smooth_stats import corpus_smooth_stats

    assert corpus_smooth_stats(tiny_corpus, "val")["mu"] == pytest.approx(np.mean([_smooth(k) for k in val["keypoints"]]))
    r = subprocess.run([sys.executable, "-m", "rewards.smooth_stats", "--corpus", str(tmp_path / "none"),
                        "--out", str(tmp_path / "x.json")], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not found" in r.stderr
    assert not (tmp_path / "x.json").exists()
