"""Real-motion import: the BVH reader and FK, units/axes/sides/resampling, retargeting to the G1, batch import.

Every BVH here is written by the test itself (a known skeleton with known angles); no dataset is needed."""
import json

import numpy as np
import pytest

from motiongen.data.bvh import parse_bvh, read_bvh
from motiongen.data.mocap import normalise, resample, to_keypoints
from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import KP

# A CMU-style skeleton, centimetres, y up, facing +z with its left at +x (the usual BVH convention).
JOINTS = [  # name, parent, offset (cm)
    ("Hips", None, (0, 0, 0)),
    ("LeftUpLeg", "Hips", (9, -6, 0)), ("LeftLeg", "LeftUpLeg", (0, -42, 0)), ("LeftFoot", "LeftLeg", (0, -40, 0)),
    ("LeftToeBase", "LeftFoot", (0, -6, 13)),
    ("RightUpLeg", "Hips", (-9, -6, 0)), ("RightLeg", "RightUpLeg", (0, -42, 0)),
    ("RightFoot", "RightLeg", (0, -40, 0)), ("RightToeBase", "RightFoot", (0, -6, 13)),
    ("Spine", "Hips", (0, 20, 0)), ("Neck", "Spine", (0, 30, 0)),
    ("LeftArm", "Spine", (17, 28, 0)), ("LeftForeArm", "LeftArm", (0, -28, 0)), ("LeftHand", "LeftForeArm", (0, -25, 0)),
    ("RightArm", "Spine", (-17, 28, 0)), ("RightForeArm", "RightArm", (0, -28, 0)),
    ("RightHand", "RightForeArm", (0, -25, 0)),
]
ROT = "Zrotation Xrotation Yrotation"


def bvh_text(frames: np.ndarray, fps: float = 30.0, joints=JOINTS, positioned=()) -> str:
    """frames: (T, 3 + 3 * J) root position (cm) then per joint Z, X, Y rotation (degrees); a joint named in
    `positioned` also has position channels (its 3 positions before its rotations, one more column triple)."""
    children = {}
    for name, parent, _ in joints:
        children.setdefault(parent, []).append(name)
    offsets = {n: o for n, _, o in joints}

    def block(name, depth):
        pad = "\t" * depth
        kind = "ROOT" if depth == 0 else "JOINT"
        chans = f"6 Xposition Yposition Zposition {ROT}" if depth == 0 or name in positioned else f"3 {ROT}"
        s = f"{pad}{kind} {name}\n{pad}{{\n{pad}\tOFFSET {' '.join(map(str, offsets[name]))}\n{pad}\tCHANNELS {chans}\n"
        kids = children.get(name, [])
        for k in kids:
            s += block(k, depth + 1)
        if not kids:
            s += f"{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET 0 -5 0\n{pad}\t}}\n"
        return s + f"{pad}}}\n"

    rows = "\n".join(" ".join(f"{v:.6f}" for v in f) for f in frames)
    return f"HIERARCHY\n{block(joints[0][0], 0)}MOTION\nFrames: {len(frames)}\nFrame Time: {1 / fps:.7f}\n{rows}\n"


def standing(T: int, root_y: float = 94.0, walk_cm_per_frame: float = 0.0) -> np.ndarray:
    f = np.zeros((T, 3 + 3 * len(JOINTS)))
    f[:, 1] = root_y
    f[:, 2] = walk_cm_per_frame * np.arange(T)  # forward along +z
    return f


def test_fk_matches_hand_computed_positions():
    # a chain A -> B (10 cm along x) -> C (10 cm along y); frame 0 turns the root 90 deg about z, frame 1 also
    # 90 deg about x
    chain = [("A", None, (0, 0, 0)), ("B", "A", (10, 0, 0)), ("C", "B", (0, 10, 0))]
    text = bvh_text(np.array([[1, 2, 3, 90, 0, 0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 90, 90, 0, 0, 0, 0, 0, 0, 0]]),
                    fps=20.0, joints=chain)
    b = parse_bvh(text, "chain.bvh")
    P = b.joint_positions()
    # frame 0: root at (1,2,3) turned 90 deg about z: B = root + Rz(90)(10,0,0) = (1,12,3); C = B + Rz(90)(0,10,0)
    np.testing.assert_allclose(P[0], [[1, 2, 3], [1, 12, 3], [-9, 12, 3]], atol=1e-9)
    # frame 1: R = Rz(90) @ Rx(90) (channel order Z, X, Y): (10,0,0) -> (0,10,0); (0,10,0) -> Rz(0,0,10) = (0,0,10)
    np.testing.assert_allclose(P[1], [[0, 0, 0], [0, 10, 0], [0, 10, 10]], atol=1e-9)
    assert b.fps == pytest.approx(20.0)


def test_position_channels_on_a_joint_replace_its_offset():
    # B's offset is 10 cm along x, but its own position channels put it 5 cm along y
    text = bvh_text(np.array([[0, 0, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0]]), joints=[("A", None, (0, 0, 0)), ("B", "A", (10, 0, 0))],
                    positioned=("B",))
    np.testing.assert_allclose(parse_bvh(text).joint_positions()[0, 1], [0, 5, 0], atol=1e-12)


def test_units_axes_and_sides(tmp_path):
    frames = standing(30, walk_cm_per_frame=3.0)  # walks forward (+z in the file) at 0.9 m/s
    b = parse_bvh(bvh_text(frames))
    kp = to_keypoints(b.joint_positions(), b.names, "cmu")
    out, info = normalise(kp, b.fps)
    assert info["units"] == "cm" and info["up"] == "y"
    # metres, z up: the shoulders are above the hips, and the legs are the file's 82 cm
    assert info["leg_length_m"] == pytest.approx(0.82, abs=1e-6)
    assert (out[:, KP["left_shoulder"], 2] > out[:, KP["left_hip"], 2] + 0.3).all()
    # facing +x at frame 0, and left stays left: the left joints at +y
    assert (out[:, KP["left_hip"], 1] > 0.05).all() and (out[:, KP["right_hip"], 1] < -0.05).all()
    assert (out[:, KP["left_hand"], 1] > 0.1).all()
    # walked forward along +x at 0.9 m/s (resampled to 20 fps over the 29/30 s); floor at the lowest foot keypoint
    assert len(out) == 20
    assert out[-1, KP["pelvis"], 0] - out[0, KP["pelvis"], 0] == pytest.approx(0.9 * 19 / 20, abs=1e-6)
    assert out[..., 2].min() == pytest.approx(0.0, abs=1e-9)
    assert info["feet_agree_with_hips"] > 0.9
    # the same file in metres and in inches reads the same
    for unit, factor in (("m", 0.01), ("inch", 1 / 2.54)):
        f2 = frames.copy()
        f2[:, :3] *= factor
        j2 = [(n, p, tuple(factor * np.array(o))) for n, p, o in JOINTS]
        b2 = parse_bvh(bvh_text(f2, joints=j2))
        out2, info2 = normalise(to_keypoints(b2.joint_positions(), b2.names), b2.fps)
        assert info2["units"] == unit
        np.testing.assert_allclose(out2, out, atol=1e-5)


def test_a_mirrored_file_shows_feet_against_the_hips():
    frames = standing(30)
    mirrored = bvh_text(frames).replace("Left", "Tmp").replace("Right", "Left").replace("Tmp", "Right")
    b = parse_bvh(mirrored)
    _, info = normalise(to_keypoints(b.joint_positions(), b.names), b.fps)
    assert info["feet_agree_with_hips"] < -0.9


def test_resampling_to_20_fps_is_linear_in_time():
    kp = np.zeros((31, 15, 3))
    kp[:, :, 0] = np.arange(31)[:, None] / 30.0  # x = t seconds
    out = resample(kp, 30.0)
    assert len(out) == 21  # 1 s at 20 fps, both ends included
    np.testing.assert_allclose(out[:, 0, 0], np.arange(21) / 20.0, atol=1e-12)


@pytest.mark.parametrize("mutate, message", [
    (lambda t: t[: t.index("MOTION") + 60], "truncated"),
    (lambda t: t.replace("Frames: 30", "Frames: 0"), "zero-length"),
    (lambda t: t.replace("94.000000", "nan", 1), "NaN"),
    (lambda t: t.replace("HIERARCHY", "HIERARCH"), "not a BVH"),
])
def test_bad_files_get_one_line_errors_naming_the_file(tmp_path, mutate, message):
    path = tmp_path / "bad.bvh"
    path.write_text(mutate(bvh_text(standing(30))))
    with pytest.raises(MotionGenError) as e:
        read_bvh(path)
    assert message in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(MotionGenError, match="not found"):
        read_bvh(tmp_path / "missing.bvh")


def test_unknown_skeleton_is_named_and_a_yaml_map_reads_it(tmp_path):
    import yaml

    from motiongen.data.mocap import SKELETON_PRESETS

    b = parse_bvh(bvh_text(standing(3)).replace("LeftUpLeg", "Thigh_L"))
    with pytest.raises(MotionGenError, match="unknown skeleton"):
        to_keypoints(b.joint_positions(), b.names, "auto")
    path = tmp_path / "map.yaml"
    path.write_text(yaml.safe_dump({**SKELETON_PRESETS["cmu"], "left_hip": "Thigh_L"}))
    kp = to_keypoints(b.joint_positions(), b.names, str(path))
    np.testing.assert_allclose(kp[0, KP["left_hip"]], b.joint_positions()[0, b.index("Thigh_L")])
    path.write_text("pelvis: Hips\n")
    with pytest.raises(MotionGenError, match="missing keypoints"):
        to_keypoints(b.joint_positions(), b.names, str(path))


def _human_walk():
    """A scripted G1 walk scaled to a 1.3x larger human (feet planted exactly where the script put them)."""
    from motiongen.data.corpus import make_clip

    clip = make_clip(0, 3, categories=["walk_forward"])
    return clip.keypoints.astype(np.float64) * 1.3, clip.contact


def test_retarget_a_walk_keeps_planted_feet_and_g1_bones():
    from motiongen.data.retarget import TOLERANCE, G1Retargeter, detect_contacts
    from motiongen.core.profiles import skeleton_profile
    from motiongen.core.skeleton import segment_lengths

    human, scripted_contact = _human_walk()
    contacts = detect_contacts(human)
    # the detector finds the scripted stance phases (an ankle or toe planted on most scripted contact frames)
    foot = contacts[:, [0, 2]] | contacts[:, [1, 3]]
    assert (foot[scripted_contact]).mean() > 0.8
    r = G1Retargeter()(human)
    q = r.quality
    assert q.ik_residual_m < TOLERANCE["ik_residual_m"] and q.foot_skate_m < TOLERANCE["foot_skate_m"]
    assert q.penetration_m <= TOLERANCE["penetration_m"] and q.limit_violation_frames == 0
    assert r.reason is None
    # keypoints are the G1's own: bone lengths within the G1 band in every frame
    prof = skeleton_profile("g1")
    seg = segment_lengths(r.keypoints)
    assert ((seg >= prof.lo) & (seg <= prof.hi)).all()
    # the stride is the G1's: the pelvis travels the human distance scaled by the leg-length ratio (about 1/1.3)
    d_h = np.linalg.norm(human[-1, 0, :2] - human[0, 0, :2])
    d_g = np.linalg.norm(r.keypoints[-1, 0, :2] - r.keypoints[0, 0, :2])
    assert d_g == pytest.approx(d_h / 1.3, rel=0.05)


def _write_dataset(root, n_good=3):
    d = root / "dataset" / "ds2"
    (d / "cfg").mkdir(parents=True)
    (d / "cfg" / "content_label.txt").write_text("dataset-2_walk\ndataset-2_wave-left-hand\n")
    (d / "cfg" / "style_label.txt").write_text("dataset-2_normal\ndataset-2_elderly\n")
    data = d / "data"
    data.mkdir()
    for i in range(n_good):
        name = f"dataset-2_walk_elderly_{i + 1:03d}"
        (data / f"{name}.bvh").write_text(bvh_text(standing(45, walk_cm_per_frame=1.0 + 0.2 * i)))
        (data / f"{name}.json").write_text(json.dumps({"content": 0, "style": 1}))
    (data / "dataset-2_walk_normal_009.bvh").write_text(bvh_text(standing(45))[:-400])  # truncated
    (data / "dataset-2_walk_normal_010.bvh").write_text(bvh_text(standing(45)))
    (data / "dataset-2_walk_normal_010.json").write_text(json.dumps({"content": 1, "style": 0}))  # does not match
    return root / "dataset"


def test_batch_import_skips_bad_clips_with_reasons_and_resumes(tmp_path, monkeypatch):
    from motiongen.data import real
    from motiongen.data.schema import load_corpus

    src = _write_dataset(tmp_path)
    out = tmp_path / "corpus"
    s = real.import_bvh(src, out, workers=1, progress=False)
    assert s["clips"] == 5 and s["accepted"] == 3, s
    lines = [json.loads(x) for x in (out / "quality.jsonl").read_text().splitlines()]
    reasons = {r["id"]: r.get("reason") for r in lines}
    assert "truncated" in reasons["dataset-2_walk_normal_009"]
    assert "label file says wave-left-hand/normal" in reasons["dataset-2_walk_normal_010"]
    dd = load_corpus(out)
    rows = [r for split in dd.values() for r in split]
    assert len(rows) == 3 and {str(r["source"]) for r in rows} == {"bvh"}
    assert {str(r["style"]) for r in rows} == {"elderly"} and {str(r["category"]) for r in rows} == {"bvh-walk"}
    assert all(len(r["texts"]) >= 5 for r in rows) and all(np.asarray(r["joint_pos"]).shape[1] == 29 for r in rows)
    # each source clip is in exactly one split (3 clips of one action: one each)
    assert sorted(len(dd[k]) for k in dd) == [1, 1, 1]
    # re-running reuses every cached clip: nothing is retargeted again, and the corpus is the same
    monkeypatch.setattr(real, "import_one", lambda job: pytest.fail(f"re-imported {job[0].clip_id}"))
    s2 = real.import_bvh(src, out, workers=1, progress=False)
    assert s2["accepted"] == 3 and s2["clips_this_run"] == 0
    dd2 = load_corpus(out)
    for k in dd:
        np.testing.assert_array_equal(np.concatenate(dd[k]["keypoints"]), np.concatenate(dd2[k]["keypoints"]))


def test_real_texts_say_the_style_and_keep_held_out_words_out():
    from motiongen.data.real_texts import describe_real, real_held_out_content_words, real_training_vocabulary
    from motiongen.data.texts import held_out_content_words, training_vocabulary

    texts = describe_real("wave-left-hand", "elderly", np.random.default_rng(0))
    assert len(texts) == 6 and all("left" in t for t in texts[:5])
    assert sum(any(w in t for w in ("elderly", "old")) for t in texts) >= 5
    assert not real_held_out_content_words() & (training_vocabulary() | real_training_vocabulary())
    assert not held_out_content_words() & real_training_vocabulary()


def test_import_throughput_benchmark_prints_json(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    src = _write_dataset(tmp_path)
    r = subprocess.run([sys.executable, "-m", "eval.benchmarks.import_throughput", "--bvh", str(src), "--clips", "5",
                        "--workers", "1"], capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout[r.stdout.index("{"):])
    assert res["clips"] == 5 and res["accepted"] == 3 and res["clips_per_minute"] > 0
