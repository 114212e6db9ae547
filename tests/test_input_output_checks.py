"""Issue 28, item 7: every output path is checked before any work, and implausible keypoints are one line before
the IK. Each command runs with a bad output (or bad keypoints) and its expensive step replaced by one that fails
the test if it is called: the error must be one line, and no work done."""
import json
import sys
from pathlib import Path

import mink
import numpy as np
import pytest

from motiongen.apps.cli import main
from motiongen.core.errors import MotionGenError
from motiongen.core.io import check_output_dir, check_output_path
from motiongen.core.robot import stand_keypoints
from motiongen.core.skeleton import G1_BONE_LENGTHS_M, SKELETON_EDGES, check_plausible_keypoints

REPO = Path(__file__).resolve().parents[1]


def _must_not_run(*args, **kwargs):
    raise AssertionError("the work started before the outputs were checked")


@pytest.fixture
def afile(tmp_path):
    """A plain file: nothing can be written under it."""
    f = tmp_path / "afile"
    f.write_text("")
    return f


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


# ------------------------------------------------------------------------------------------------ the helper
def test_check_output_path(tmp_path, afile, monkeypatch):
    # a folder that does not exist yet is fine (the writers make it); the check itself makes nothing
    assert check_output_path(tmp_path / "new" / "dir" / "v.gif", (".gif", ".mp4")) == tmp_path / "new/dir/v.gif"
    assert not (tmp_path / "new").exists()
    assert check_output_dir(tmp_path / "new" / "run") == tmp_path / "new/run" and not (tmp_path / "new").exists()
    with pytest.raises(MotionGenError, match=r"v\.avi: the animation must be a \.gif or \.mp4 file"):
        check_output_path(tmp_path / "v.avi", (".gif", ".mp4"), "animation")
    with pytest.raises(MotionGenError, match="is a folder"):
        check_output_path(tmp_path, (), "result")
    with pytest.raises(MotionGenError, match="not a writable folder"):
        check_output_path(afile / "x" / "r.json", (".json",), "result")
    with pytest.raises(MotionGenError, match="is a file"):
        check_output_dir(afile, "corpus folder")
    assert check_output_path(tmp_path / "v.mp4") == tmp_path / "v.mp4"  # imageio-ffmpeg is a dependency

    import imageio_ffmpeg

    def no_ffmpeg():
        raise RuntimeError("No ffmpeg exe could be found.")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", no_ffmpeg)
    with pytest.raises(MotionGenError, match="writing .mp4 needs an ffmpeg writer") as err:
        check_output_path(tmp_path / "v.mp4", (".gif", ".mp4"), "animation")
    assert "\n" not in str(err.value) and "use a .gif path instead" in str(err.value)
    assert check_output_path(tmp_path / "v.gif", (".gif", ".mp4"))  # a GIF needs no ffmpeg


# ------------------------------------------------------------------------------------------------ commands
@pytest.mark.parametrize("argv, work, needle", [
    (["data", "build", "--out", "{afile}/corpus"], "motiongen.data.corpus.build_corpus", "not a writable folder"),
    (["data", "build", "--out", "{afile}"], "motiongen.data.corpus.build_corpus", "is a file"),
    (["data", "build", "--out", "{tmp}/c", "--bvh", "{tmp}", "--bvh-corpus", "{afile}/b"],
     "motiongen.data.real.find_bvh", "imported corpus folder"),
    (["data", "combine", "--scripted", "{tmp}/a", "--real", "{tmp}/b", "--out", "{afile}/c"],
     "motiongen.data.real.combine_corpora", "not a writable folder"),
    (["data", "import-humanml3d", "--root", "{tmp}", "--out", "{afile}/c"],
     "motiongen.data.humanml3d.import_humanml3d", "not a writable folder"),
    (["data", "import-bvh", "--bvh", "{tmp}", "--out", "{afile}/c"], "motiongen.data.real.import_bvh",
     "not a writable folder"),
    (["data", "preview", "{tmp}", "--out", "{tmp}/p.avi"], "motiongen.data.schema.load_corpus", ".gif or .mp4"),
    (["data", "preview", "--bvh", "{tmp}/x.bvh", "--out", "{afile}/p.gif"], "motiongen.data.real.source_keypoints",
     "not a writable folder"),
    (["data", "stats", "{tmp}", "--json", "{afile}/s.json"], "motiongen.data.schema.load_corpus",
     "not a writable folder"),
    (["export-motions", "{tmp}", "--out", "{afile}/m"], "tracker.export_motions.export_motions",
     "not a writable folder"),
    (["references", "--corpus", "{tmp}", "--out", "{afile}/r"], "motiongen.apps.references.build_references",
     "not a writable folder"),
    (["track", "{tmp}/m.npz", "--replay", "--video", "{tmp}/v.avi"], "tracker.track.load_motion", ".gif or .mp4"),
    (["track", "{tmp}/m.npz", "--replay", "--json", "{afile}/r.json"], "tracker.track.load_motion",
     "not a writable folder"),
    (["generate", "wave", "--simulate", "--video", "{tmp}/v.avi"],
     "motiongen.apps.generate.MotionGenerator.from_pretrained", ".gif or .mp4"),
    (["generate", "wave", "--simulate", "--json", "{afile}/r.json"],
     "motiongen.apps.generate.MotionGenerator.from_pretrained", "not a writable folder"),
    (["train-lm", "--config", "{repo}/configs/lm_tiny.yaml", "--output-dir", "{tmp}/run", "--export-dir", "{afile}/e"],
     "motiongen.lm.train.CLI.train_fn", "export folder"),
    (["train-evaluator", "--config", "{repo}/configs/evaluator_tiny.yaml", "--output-dir", "{tmp}/run",
      "--export-dir", "{afile}/e"], "eval.train_evaluator.CLI.train_fn", "export folder"),
])
def test_a_bad_output_is_one_line_before_any_work(argv, work, needle, tmp_path, afile, capsys, monkeypatch):
    monkeypatch.setattr(work, _must_not_run)
    argv = [a.format(afile=afile, tmp=tmp_path, repo=REPO) for a in argv]
    assert main(argv) == 2
    _one_line_error(capsys, needle)


def test_a_missing_mp4_writer_is_one_line_before_the_simulation(tmp_path, capsys, monkeypatch):
    """The two cases of the issue, with no ffmpeg: `track --video missing/dir/v.mp4` and `generate --simulate
    --video missing/dir/v.mp4` stop at once (with ffmpeg they write there, the folder made)."""
    import imageio_ffmpeg

    def no_ffmpeg():
        raise RuntimeError("No ffmpeg exe could be found.")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", no_ffmpeg)
    monkeypatch.setattr("tracker.track.track_motion", _must_not_run)
    monkeypatch.setattr("tracker.track.load_motion", _must_not_run)
    monkeypatch.setattr("motiongen.apps.generate.MotionGenerator.from_pretrained", _must_not_run)
    video = str(tmp_path / "missing" / "dir" / "v.mp4")
    assert main(["track", str(tmp_path / "m.npz"), "--replay", "--video", video]) == 2
    _one_line_error(capsys, "ffmpeg")
    assert main(["generate", "wave", "--simulate", "--video", video]) == 2
    _one_line_error(capsys, "ffmpeg")
    assert not (tmp_path / "missing").exists()


def test_smooth_stats_checks_its_output_first(tmp_path, afile, capsys, monkeypatch):
    import rewards.smooth_stats as ss

    monkeypatch.setattr(ss, "corpus_smooth_stats", _must_not_run)
    assert ss.main(["--corpus", str(tmp_path), "--out", str(afile / "s.json")]) == 2
    _one_line_error(capsys, "not a writable folder")


def test_generate_simulate_video_failure_is_one_line_and_keeps_the_results(tmp_path, capsys, monkeypatch):
    """After the simulation, a video that cannot be written is one line (exit 2), as in `motiongen track`; the
    motion and the JSON are written before it."""
    import argparse

    from motiongen.apps import generate

    kp = np.repeat(stand_keypoints()[None], 5, axis=0).astype(np.float32)
    result = {"command": "wave", "steps_planned": ["wave"], "fell": False, "fell_at": None,
              "steps": [{"step": 0, "text": "wave", "frames": 5, "fell": False, "transition_error_mm": None,
                         "tracking_error_m": 0.01}]}
    extras = {"keypoints": kp, "sim_qpos": np.zeros((2, 36)), "captions": ["wave"] * 5, "rate": 50.0,
              "lead_frames": 0}
    monkeypatch.setattr(generate, "simulate_command", lambda *a, **k: (result, extras))

    def disk_full(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr("tracker.track.render_video", disk_full)
    args = argparse.Namespace(text="wave", policy=None, replay=True, seed=0, threads=1, max_steps=None,
                              out=str(tmp_path / "m.npz"), json=str(tmp_path / "r.json"),
                              video=str(tmp_path / "v.mp4"))
    assert generate._run_simulated(None, args, None) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: video not written: disk full" in err
    assert json.loads((tmp_path / "r.json").read_text())["command"] == "wave" and (tmp_path / "m.npz").is_file()


# ------------------------------------------------------------------------------------------------ keypoints
def test_g1_bone_lengths_are_the_mjcf_ones():
    kp = stand_keypoints()
    e = np.array(SKELETON_EDGES)
    np.testing.assert_allclose(np.linalg.norm(kp[e[:, 0]] - kp[e[:, 1]], axis=-1), G1_BONE_LENGTHS_M, atol=1e-4)


@pytest.mark.parametrize("scale, needle", [
    (1e6, "a position 1.08e+06 m from the origin"),
    (100.0, "the pelvis-left_hip bone is 12.1 m long, outside 0.0364-0.364 m (0.3-3x the G1's 0.121 m; 15 of 15"),
    (0.2, "bone is 0.0242 m long"),
])
def test_implausible_keypoints_name_the_bone_and_the_range(scale, needle):
    stand = np.repeat(stand_keypoints()[None], 3, axis=0)
    with pytest.raises(MotionGenError) as err:
        check_plausible_keypoints(stand * scale, "m.npz keypoints")
    msg = str(err.value)
    assert needle in msg and "\n" not in msg and msg.endswith("are the keypoints in metres?")


def test_one_long_bone_is_named():
    kp = np.repeat(stand_keypoints()[None], 3, axis=0)
    kp[:, 11] += [0.0, 0.0, -1.0]  # the left hand a metre below the elbow: an arm no body has
    with pytest.raises(MotionGenError, match=r"left_elbow-left_hand bone is [\d.]+ m long.*1 of 15 bones outside"):
        check_plausible_keypoints(kp)
    for scale in (0.5, 1.0, 1.9):  # a small robot, the G1, a tall human (scaled about the floor)
        check_plausible_keypoints(np.repeat(stand_keypoints()[None], 3, axis=0) * scale)


def test_the_ik_refuses_implausible_keypoints_before_solving(monkeypatch):
    from tracker.retarget import Retargeter

    rt = Retargeter()
    monkeypatch.setattr(mink, "solve_ik", _must_not_run)
    kp = np.repeat(stand_keypoints()[None], 3, axis=0)
    with pytest.raises(MotionGenError, match="retarget keypoints: a position"):
        rt(kp * 1e6)
    with pytest.raises(MotionGenError, match="retarget keypoints: the .* bone is"):
        rt(kp * 1e-3)

    def no_solution(*a, **k):
        raise mink.NoSolutionFound("daqp")

    monkeypatch.setattr(mink, "solve_ik", no_solution)
    with pytest.raises(MotionGenError, match=r"retarget: the IK found no solution at frame 0 of 3") as err:
        rt(kp)
    assert "\n" not in str(err.value)


def test_track_with_huge_keypoints_is_one_line_before_the_ik(tmp_path, capsys, monkeypatch):
    path = tmp_path / "big.npz"
    np.savez(path, keypoints=np.repeat(stand_keypoints()[None], 10, axis=0) * 1e6, fps=20)
    monkeypatch.setattr(mink, "solve_ik", _must_not_run)
    monkeypatch.setattr("tracker.track.track_motion", _must_not_run)
    assert main(["track", str(path), "--replay"]) == 2
    _one_line_error(capsys, "big.npz keypoints: a position", "are the keypoints in metres?")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
