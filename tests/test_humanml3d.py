"""HumanML3D import: joint mapping, y-up -> z-up axes, floor, caption-tag sub-clips, splits, bad input."""
import numpy as np
import pytest

from motiongen.data.humanml3d import H3D_TO_Z_UP, convert_joints, import_humanml3d
from motiongen.data.mocap import SMPL_TO_OURS
from motiongen.data.schema import load_corpus
from motiongen.core.errors import MotionGenError
from motiongen.core.geometry import heading
from motiongen.core.skeleton import KP

FOOT_Y = 0.03  # lowest foot height in the fixture (y up); the importer moves it to z = 0


def smpl_pose():
    """A (22, 3) y-up SMPL pose facing +z (left = +x), every joint at a distinct, known place."""
    j = np.zeros((22, 3))
    j[:, 1] = 0.9 + 0.01 * np.arange(22)  # distinct heights, overwritten for the legs below
    j[0] = [0.0, 0.9, 0.0]                                      # pelvis
    j[1], j[2] = [0.1, 0.85, 0.0], [-0.1, 0.85, 0.0]            # left / right hip
    j[4], j[5] = [0.11, 0.5, 0.01], [-0.11, 0.5, 0.01]          # knees
    j[7], j[8] = [0.12, 0.08, 0.0], [-0.12, 0.08, 0.0]          # ankles
    j[10], j[11] = [0.12, FOOT_Y, 0.12], [-0.12, FOOT_Y, 0.12]  # feet, toes forward (+z)
    j[16], j[17] = [0.18, 1.4, 0.0], [-0.18, 1.4, 0.0]          # shoulders
    j[18], j[19] = [0.2, 1.15, 0.02], [-0.2, 1.15, 0.02]        # elbows
    j[20], j[21] = [0.22, 0.9, 0.05], [-0.22, 0.9, 0.05]        # wrists
    return j


def walking_clip(t, speed=0.02):
    clip = np.repeat(smpl_pose()[None], t, axis=0)
    clip[:, :, 2] += speed * np.arange(t)[:, None]  # walks along +z, HumanML3D's forward
    clip[:, 20, 1] += 0.001 * np.arange(t)  # left wrist rises: frames are distinguishable
    return clip.astype(np.float32)


def make_h3d(root, clips, texts, splits):
    (root / "new_joints").mkdir(parents=True)
    (root / "texts").mkdir()
    for name, arr in clips.items():
        np.save(root / "new_joints" / f"{name}.npy", arr)
    for name, lines in texts.items():
        (root / "texts" / f"{name}.txt").write_text("\n".join(lines) + "\n")
    for split, names in splits.items():
        (root / f"{split}.txt").write_text("\n".join(names) + "\n")
    return root


def standard_fixture(root):
    clips = {"000001": walking_clip(100), "000002": walking_clip(60), "000003": walking_clip(250),
             "M000001": walking_clip(80)}
    texts = {
        "000001": ["a person walks forward.#a/DET person/NOUN walk/VERB forward/ADV#0.0#0.0",
                   "someone strolls ahead#someone/PRON stroll/VERB#0.0#0.0",
                   "a person takes steps#a/DET person/NOUN#1.0#3.5",      # frames 20:70 -> sub-clip 000001_0
                   "walking in a line#walk/VERB#1.0#3.5",                 # same span: same sub-clip
                   "a short bit#short/ADJ#0.0#1.0",                       # 20 frames < 40: dropped
                   "the end part#end/NOUN#2.5#5.0"],                      # frames 50:100 -> 000001_2
        "000002": ["walks#walk/VERB#nan#nan"],                            # NaN tags mean whole clip
        "000003": ["too long overall#long/ADJ#0.0#0.0",                   # 250 >= 200 frames: dropped
                   "the middle of a long walk#walk/NOUN#2.0#5.0"],        # 60-frame sub-clip kept
        "M000001": ["a person walks forward, mirrored#walk/VERB#0.0#0.0"],
    }
    splits = {"train": ["000001", "000003"], "val": ["000002"], "test": ["M000001"]}
    return make_h3d(root, clips, texts, splits), clips


def test_convert_joints_mapping_axes_and_floor():
    clip = walking_clip(5)
    kp = convert_joints(clip)
    assert kp.shape == (5, 15, 3) and kp.dtype == np.float32
    assert np.isclose(np.linalg.det(H3D_TO_Z_UP), 1.0)  # a rotation, not a reflection
    # SMPL 1 (left hip) lands at our left_hip, SMPL 11 (right foot) at our right_toe, SMPL 20 at left_hand
    for ours, smpl in [("left_hip", 1), ("right_toe", 11), ("left_hand", 20), ("right_elbow", 19)]:
        assert SMPL_TO_OURS[KP[ours]] == smpl
        x, y, z = clip[0, smpl]
        np.testing.assert_allclose(kp[0, KP[ours]], [z, x, y - FOOT_Y], atol=1e-6)
    # +y (up) -> +z, feet on the floor
    assert kp[0, KP["pelvis"], 2] == pytest.approx(0.9 - FOOT_Y, abs=1e-6)
    assert kp[..., 2].min() == pytest.approx(0.0, abs=1e-6)
    # forward +z -> +x: the walk goes along +x, the body faces +x, its left side is at +y
    assert kp[-1, KP["pelvis"], 0] - kp[0, KP["pelvis"], 0] == pytest.approx(0.08, abs=1e-6)
    np.testing.assert_allclose(heading(kp), 0.0, atol=1e-6)
    assert kp[0, KP["left_hip"], 1] > 0 > kp[0, KP["right_hip"], 1]
    assert kp[0, KP["left_toe"], 0] > kp[0, KP["left_ankle"], 0]  # toes point forward


@pytest.mark.parametrize("bad, match", [
    (np.zeros((5, 21, 3)), "shape"),
    (np.zeros((0, 22, 3)), "shape"),
    (np.full((5, 22, 3), np.inf), "NaN or inf"),
])
def test_convert_joints_rejects(bad, match):
    with pytest.raises(MotionGenError, match=match):
        convert_joints(bad, what="x.npy")


def test_import_round_trip(tmp_path):
    root, clips = standard_fixture(tmp_path / "h3d")
    out = import_humanml3d(root, tmp_path / "corpus", retarget=False)
    dd = load_corpus(out)
    rows = {split: {r["id"]: r for r in dd[split]} for split in ("train", "val", "test")}
    assert sorted(rows["train"]) == ["000001", "000001_0", "000001_2", "000003_0"]
    assert sorted(rows["val"]) == ["000002"] and sorted(rows["test"]) == ["M000001"]

    whole = rows["train"]["000001"]
    assert list(whole["texts"]) == ["a person walks forward.", "someone strolls ahead"]
    assert whole["category"] == "humanml3d" and whole["fps"] == 20 and whole["length"] == 100
    assert len(whole["joint_pos"]) == 0 and len(whole["root_pos"]) == 0 and len(whole["root_quat"]) == 0
    full = convert_joints(clips["000001"])
    np.testing.assert_allclose(whole["keypoints"], full, atol=1e-6)

    sub = rows["train"]["000001_0"]  # tags 1.0#3.5 s -> frames 20:70, both captions of that span
    assert sub["length"] == 50 and list(sub["texts"]) == ["a person takes steps", "walking in a line"]
    np.testing.assert_allclose(sub["keypoints"], full[20:70], atol=1e-6)
    np.testing.assert_allclose(rows["train"]["000001_2"]["keypoints"], full[50:100], atol=1e-6)

    long_sub = rows["train"]["000003_0"]  # from a 250-frame clip whose whole-clip entry is dropped
    np.testing.assert_allclose(long_sub["keypoints"], convert_joints(clips["000003"])[40:100], atol=1e-6)
    assert list(rows["val"]["000002"]["texts"]) == ["walks"]


def _bad_fixture(root, kind):
    root, clips = standard_fixture(root)
    if kind == "nan":
        arr = clips["000002"].copy()
        arr[3, 5, 1] = np.nan
        np.save(root / "new_joints" / "000002.npy", arr)
        return "000002.npy", "NaN"
    if kind == "shape":
        np.save(root / "new_joints" / "000001.npy", np.zeros((50, 24, 3), dtype=np.float32))
        return "000001.npy", "shape"
    if kind == "missing_split":
        (root / "val.txt").unlink()
        return "val.txt", "not found"
    if kind == "empty_split":
        (root / "test.txt").write_text("\n")
        return "test.txt", "no clips"
    if kind == "all_dropped":
        (root / "texts" / "M000001.txt").write_text("tiny#t#0.0#1.0\n")  # only a too-short sub-clip
        return "test.txt", "no clip"
    if kind == "missing_npy":
        (root / "new_joints" / "M000001.npy").unlink()
        return "M000001.npy", "not found"
    if kind == "missing_text":
        (root / "texts" / "000002.txt").unlink()
        return "000002.txt", "not found"
    if kind == "bad_line":
        (root / "texts" / "000002.txt").write_text("no tags here\n")
        return "000002.txt:1", "caption#tokens#start#end"
    if kind == "pickle":
        np.save(root / "new_joints" / "000002.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
        return "000002.npy", "numeric"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["nan", "shape", "missing_split", "empty_split", "all_dropped", "missing_npy",
                                  "missing_text", "bad_line", "pickle"])
def test_bad_input_named_and_nothing_written(tmp_path, kind):
    fname, match = _bad_fixture(tmp_path / "h3d", kind)
    out = tmp_path / "out" / "corpus"
    with pytest.raises(MotionGenError, match=match) as err:
        import_humanml3d(tmp_path / "h3d", out)
    assert fname in str(err.value)
    assert not out.exists() and not (tmp_path / "out").exists()


def test_missing_folders(tmp_path):
    with pytest.raises(MotionGenError, match="root folder not found"):
        import_humanml3d(tmp_path / "nope", tmp_path / "out")
    (tmp_path / "h3d" / "new_joints").mkdir(parents=True)
    with pytest.raises(MotionGenError, match="texts"):
        import_humanml3d(tmp_path / "h3d", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_cli_import_humanml3d(tmp_path):
    import subprocess
    import sys

    root = tmp_path / "h3d"
    standard_fixture(root)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "motiongen.apps.cli", "data", "import-humanml3d", "--root", str(root),
                        "--out", str(out), "--workers", "1"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    from motiongen.data.schema import load_corpus
    dd = load_corpus(out)
    assert len(dd["train"]) > 0 and dd["train"][0]["keypoints"].shape[1:] == (15, 3)
    assert np.asarray(dd["train"][0]["joint_pos"]).shape[1:] == (29,)  # retargeted by default
    r = subprocess.run([sys.executable, "-m", "motiongen.apps.cli", "data", "import-humanml3d", "--root",
                        str(tmp_path / "nope"), "--out", str(tmp_path / "o2")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and not (tmp_path / "o2").exists()


def test_import_retargets_every_clip_to_the_g1(tmp_path):
    import json

    from motiongen.core.profiles import skeleton_profile
    from motiongen.core.skeleton import segment_lengths

    root, _ = standard_fixture(tmp_path / "h3d")
    human = load_corpus(import_humanml3d(root, tmp_path / "human", retarget=False))
    out = import_humanml3d(root, tmp_path / "g1", workers=1, progress=False)
    dd = load_corpus(out)
    listed = [json.loads(x) for x in (out / "quality.jsonl").read_text().splitlines()]
    assert sorted(q["id"] for q in listed) == sorted(str(i) for s in human.values() for i in s["id"])
    prof = skeleton_profile("g1")
    for split in dd.values():
        for row in split:
            kp, jp = np.asarray(row["keypoints"]), np.asarray(row["joint_pos"])
            assert jp.shape == (len(kp), 29) and str(row["source"]) == "humanml3d"
            seg = segment_lengths(kp)
            assert ((seg >= prof.lo) & (seg <= prof.hi)).all()  # the G1's bones, not the human's
