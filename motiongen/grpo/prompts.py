"""GRPO's prompts: training-split clips with the pose slot filled by real poses (a clip's own first frame, the last
frame of another clip, the stand pose, or with `start_pose: any_frame` a frame from anywhere in another clip, as
the pose-aware SFT draws them), so the consistency reward has something to teach."""
from __future__ import annotations

import numpy as np

from motiongen.grpo.config import ANY_FRAME_STREAM, MotionArgs

POSE_SOURCES = ("first_frame", "other_last_frame", "stand", "any_frame")  # the order of the draws


def build_prompts(margs: MotionArgs, vq, split, rng: np.random.Generator, seed: int = 0):
    """Rows (prompt, gt_index, clip, pose, pose_source, source_clip, source_frame) and the canonical ground-truth
    motions they point to. `clip` is the prompt's clip (its text, its motion), `source_clip`/`source_frame` the
    corpus frame the pose slot holds (indices in `split`; -1, -1 for the stand pose), canonicalised on its own
    (pelvis at the origin, heading +x).

    With `start_pose: any_frame`, an any_frame prompt's frame is `motiongen.lm.start_poses.source_frame(lengths,
    clip, 0, seed, ANY_FRAME_STREAM)`: anywhere in another clip, deterministic in (seed, clip) alone. Its ground
    truth, for the SFT reward, is what the pose-aware SFT trains on for such a start: the transition from that
    frame into the clip followed by the clip (`started_clip`), canonicalised at its first frame."""
    from motiongen.core.geometry import canonicalize
    from motiongen.lm.prompt import build_prompt
    from motiongen.core.robot import stand_keypoints

    n = min(margs.n_prompts, len(split))
    picked = rng.choice(len(split), size=n, replace=False)
    gts, rows = [], []
    stand = canonicalize(stand_keypoints()[None])[0][0]
    fr = margs.pose_sources
    any_frame = margs.start_pose == "any_frame"
    names = POSE_SOURCES if any_frame else POSE_SOURCES[:3]
    probs = np.array([fr[k] for k in names], dtype=np.float64)
    probs /= probs.sum()
    all_kp = split["keypoints"]
    if any_frame:
        from motiongen.lm.start_poses import source_frame, started_clip
        from motiongen.core.robot import g1_kinematics

        kin, lengths = g1_kinematics(), [len(k) for k in all_kp]
        robot = split.select_columns(["joint_pos", "root_pos", "root_quat"])

    def state(clip, k):  # (q, root_pos, root_quat) of frame k of a clip
        row = robot[clip]
        return tuple(np.asarray(row[c][k], dtype=np.float64) for c in ("joint_pos", "root_pos", "root_quat"))

    for j, i in enumerate(picked):
        i = int(i)
        raw = np.asarray(all_kp[i], dtype=np.float32)
        texts = list(split[i]["texts"])
        text = texts[int(rng.integers(len(texts)))]
        src = int(rng.choice(len(names), p=probs))
        kp, _ = canonicalize(raw)
        if src == 0:
            source, pose = (i, 0), kp[0]
        elif src == 2:
            source, pose = (-1, -1), stand
        else:
            if src == 1:
                other = int(rng.integers(len(split)))
                source = (other, len(all_kp[other]) - 1)
            else:  # any_frame: the target is the SFT's transition from that frame into the clip, then the clip
                source = source_frame(lengths, i, 0, seed, ANY_FRAME_STREAM)
                seq, _ = started_clip(kin, state(*source), state(i, 0), raw)
                kp, _ = canonicalize(seq)
            pose = canonicalize(np.asarray(all_kp[source[0]][source[1]], dtype=np.float32)[None])[0][0]
        gts.append(kp)
        tokens = vq.pose_tokens(pose)[0]
        rows.append({"prompt": build_prompt(text, tokens), "gt_index": j, "clip": i, "pose": pose.reshape(-1).tolist(),
                     "pose_source": names[src], "source_clip": int(source[0]), "source_frame": int(source[1])})
    return rows, gts
