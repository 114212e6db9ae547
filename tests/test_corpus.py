import json
import subprocess
import sys

import numpy as np
import pytest

from motiongen.data import motions as M
from motiongen.data.corpus import Solver, build_corpus, make_clip, make_clips
from motiongen.data.schema import COLUMNS, load_corpus
from motiongen.data.stats import clip_physics, corpus_stats
from motiongen.core.errors import MotionGenError
from motiongen.core.robot import g1_kinematics
from motiongen.core.profiles import skeleton_profile
from motiongen.core.skeleton import segment_lengths


def test_at_least_24_categories_each_makes_a_valid_clip():
    assert len(M.CATEGORIES) >= 24
    solver = Solver()
    kin = g1_kinematics()
    g1 = skeleton_profile("g1")
    for k, cat in enumerate(M.CATEGORIES):
        clip = make_clip(11, k, solver, categories=[cat])
        T = clip.keypoints.shape[0]
        assert 40 <= T <= 200, cat
        assert len(set(clip.texts)) >= 5, (cat, clip.texts)
        assert kin.within_limits(clip.joint_pos, tol=1e-4).all(), cat
        # keypoints are FK of the stored joint angles and root pose
        np.testing.assert_allclose(kin.keypoints(clip.joint_pos, clip.root_pos, clip.root_quat), clip.keypoints, atol=1e-4)
        # rigid bones of the G1
        np.testing.assert_allclose(segment_lengths(clip.keypoints), np.broadcast_to(g1.nominal, (T, 6)), atol=1e-3)
        ph = clip_physics(clip.joint_pos, clip.root_pos, clip.root_quat, cat)
        assert ph["min_sole_z"] > -0.006, cat
        assert ph["max_vel_ratio"] <= 1.0, cat
        if cat == "stand":
            assert ph["stand_floor_error"] < 0.015
        if cat.startswith("walk") or cat.startswith("side_step"):
            assert ph["max_slide"] < 0.02, cat


def test_motion_semantics_on_keypoints():
    """The scripts do what their names say, measured on the keypoints."""
    solver = Solver()
    def kp(cat, i=0):
        c = make_clip(12, i, solver, categories=[cat])
        return c.keypoints, c
    wave, _ = kp("wave_right")
    assert (wave[:, 14, 2] - wave[:, 12, 2]).max() > 0.05  # right hand above right shoulder
    assert (wave[:, 11, 2] - wave[:, 9, 2]).max() < 0.0  # left hand stays low
    squat, _ = kp("squat")
    assert squat[:, 0, 2].max() - squat[:, 0, 2].min() > 0.1  # pelvis goes down and up
    walk, _ = kp("walk_forward")
    from motiongen.core.geometry import canonicalize
    cw, _ = canonicalize(walk)
    assert cw[-1, 0, 0] > 0.3  # travels forward along its initial heading
    back, _ = kp("walk_backward")
    assert canonicalize(back)[0][-1, 0, 0] < -0.15
    jump, c = kp("jump_in_place")
    soles = g1_kinematics().sole_points(c.joint_pos, c.root_pos, c.root_quat)[..., 2].min(axis=(1, 2))
    assert soles.max() > 0.03  # both feet leave the floor
    left, _ = kp("turn_left")
    from motiongen.core.geometry import heading
    dyaw = np.angle(np.exp(1j * (heading(left[-1]) - heading(left[0]))))
    assert dyaw > np.deg2rad(30)


def test_build_is_deterministic_and_has_schema(tiny_corpus, tmp_path):
    dd = load_corpus(tiny_corpus)
    assert set(dd) == {"train", "val", "test"}
    assert len(dd["train"]) == 72 and len(dd["val"]) == 9 and len(dd["test"]) == 9
    assert set(COLUMNS) <= set(dd["train"].column_names)
    row = dd["train"][0]
    T = int(row["length"])
    assert row["keypoints"].shape == (T, 15, 3) and row["keypoints"].dtype == np.float32
    assert row["joint_pos"].shape == (T, 29) and row["root_pos"].shape == (T, 3) and row["root_quat"].shape == (T, 4)
    assert int(row["fps"]) == 20
    # same seed -> byte-identical keypoints; extra test clips are appended to test and change nothing else
    again = build_corpus(tmp_path / "again", n_clips=90, seed=1, workers=1, progress=False, extra_test=3)
    dd2 = load_corpus(again)
    for split in dd:
        assert list(dd[split]["id"]) == list(dd2[split]["id"])[:len(dd[split])]
        for a, b in zip(dd[split]["keypoints"], dd2[split]["keypoints"]):
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes()
    assert len(dd2["train"]) == 72 and len(dd2["val"]) == 9
    assert list(dd2["test"]["id"])[9:] == ["g1_1_000090", "g1_1_000091", "g1_1_000092"]
    # a different seed gives different clips
    other = make_clips(2, [0], Solver())[0]
    assert other.keypoints.shape != np.asarray(dd["train"][0]["keypoints"]).shape or not np.allclose(
        other.keypoints, dd["train"][0]["keypoints"])


def test_corpus_stats_on_tiny_corpus(tiny_corpus):
    res = corpus_stats(load_corpus(tiny_corpus), progress=False)
    assert res["clips"] == 90
    assert res["min_distinct_texts_per_clip"] >= 5
    assert 0.1 < res["composition_fraction"] < 0.5
    assert max(res["bone_length_spread_mm"].values()) < 1.0
    assert res["all_joints_within_limits"]
    assert res["max_joint_velocity_over_limit_ratio"] <= 1.0
    assert res["lowest_sole_point_min_cm"] > -0.6


def test_compositions_are_continuous():
    solver = Solver()
    clip = make_clip(5, 0, solver, categories=["wave_right", "squat"])
    assert clip.category == "wave_right+squat"
    from motiongen.lm.prompt import split_command

    assert all(len(split_command(t)) == 2 for t in clip.texts), clip.texts  # every text splits back into its parts
    seam = clip.starts[1]
    assert 0 < seam < len(clip.keypoints) - 1
    step = np.linalg.norm(np.diff(clip.keypoints[seam - 2:seam + 3], axis=0), axis=-1).max()
    assert step < 0.01  # both parts are at rest at the seam: no jump (m per frame at 20 fps)


def test_motions_do_not_depend_on_the_texts(monkeypatch):
    """Texts are drawn after a clip's motion from its own stream: other templates give other texts and the same
    motion, byte for byte (so widening the texts leaves every corpus motion as it was)."""
    from motiongen.data import corpus, texts

    solver = Solver()
    before = corpus.make_clips(3, [0, 1, 2, 7], solver)
    other = {c: tuple([["{subj} does it"]] * 2 + [["do it {reps}", "again"]] * 2) for c in texts.T}
    monkeypatch.setattr(texts, "T", other)
    monkeypatch.setattr(corpus, "describe", texts.describe)
    after = corpus.make_clips(3, [0, 1, 2, 7], solver)
    for a, b in zip(before, after):
        assert a.texts != b.texts
        for name in ("keypoints", "joint_pos", "root_pos", "root_quat"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes()


def test_bad_inputs(tmp_path):
    with pytest.raises(MotionGenError, match="at least 3"):
        build_corpus(tmp_path / "x", n_clips=2)
    with pytest.raises(MotionGenError, match="not found"):
        load_corpus(tmp_path / "missing")
    (tmp_path / "junk").mkdir()
    with pytest.raises(MotionGenError, match="not a corpus"):
        load_corpus(tmp_path / "junk")
    with pytest.raises(MotionGenError, match="unknown motion categories"):
        make_clip(0, 0, Solver(), categories=["moonwalk"])


def _cli(*args, check=True):
    r = subprocess.run([sys.executable, "-m", "motiongen.apps.cli", *args], capture_output=True, text=True)
    if check:
        assert r.returncode == 0, r.stderr
    return r


def test_cli_build_stats_preview(tmp_path):
    out = tmp_path / "c"
    _cli("data", "build", "--out", str(out), "--clips", "12", "--extra-test", "2", "--workers", "1")
    r = _cli("data", "stats", str(out), "--json", str(tmp_path / "s.json"))
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["clips"] == 14 and stats["splits"]["test"] == 1 + 2
    r = _cli("data", "preview", str(out), "--out", str(tmp_path / "p.gif"), "--max-frames", "10")
    assert (tmp_path / "p.gif").stat().st_size > 1000
    r = _cli("data", "preview", str(out), "--ids", "nope", "--out", str(tmp_path / "q.gif"), check=False)
    assert r.returncode == 2 and "not found" in r.stderr and "Traceback" not in r.stderr
    r = _cli("data", "stats", str(tmp_path / "nothing"), check=False)
    assert r.returncode == 2 and "corpus folder not found" in r.stderr


def test_every_command_has_help():
    from motiongen.apps.cli import COMMANDS
    r = _cli("--help")
    for name in COMMANDS:
        assert name in r.stdout
    r = _cli("data", "--help")
    assert "build" in r.stdout
