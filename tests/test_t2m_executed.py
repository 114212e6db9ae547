"""Table 1's physical block (`python -m eval.t2m_table --executed`): what counts as executed after a fall (hand-made
sim trajectories), bad input, and a small run on tiny models through mink IK and the shipped tracker policy."""
import csv
import json
import math

import numpy as np
import pytest

from eval.executed import executed_keypoints, tracking_error
from motiongen.core.errors import MotionGenError, run_script


def _linear_sim(steps: int, rate: float = 50.0) -> np.ndarray:
    """Sim keypoints whose every coordinate is the time of their step, (i + 1) / rate."""
    t = (np.arange(steps) + 1) / rate
    return np.broadcast_to(t[:, None, None], (steps, 15, 3)).copy()


def test_executed_keypoints_without_a_fall_cover_every_frame():
    ex = executed_keypoints(_linear_sim(100), 50.0, 41, 20.0)  # 2 s at 50 Hz, 41 frames at 20 fps
    assert ex.shape == (41, 15, 3) and ex.dtype == np.float32
    # frame k at k / 20 s; frame 0 lies before the first step (0.02 s) and takes its value
    np.testing.assert_allclose(ex[:, 0, 0], np.r_[0.02, np.arange(1, 41) / 20.0], atol=1e-6)
    # A generated motion (4 L frames) ends between two control steps: 16 frames = 0.75 s, 37 steps end at 0.74 s;
    # without a fall its last frame is still executed (the last step's value)
    ex = executed_keypoints(_linear_sim(37), 50.0, 16, 20.0)
    assert len(ex) == 16 and ex[-1, 0, 0] == pytest.approx(0.74, abs=1e-6)


def test_a_fall_halfway_keeps_exactly_the_frames_before_it():
    # a 2 s motion (41 frames); the fall is detected on step 50 (t = 1.0 s), the last one recorded
    sim = _linear_sim(50)
    sim[-1] = 99.0  # the fall step itself (a fallen or diverged robot) is never scored
    ex = executed_keypoints(sim, 50.0, 41, 20.0, fell=True)
    assert ex.shape == (20, 15, 3)  # frames 0..19 (t <= 0.98 s, the step before the fall); frame 20 is at the fall
    np.testing.assert_allclose(ex[1:, 0, 0], np.arange(1, 20) / 20.0, atol=1e-6)
    assert ex.max() < 1.0
    # the same trajectory without a fall: every frame (the recorded steps end there, the rest is held)
    assert len(executed_keypoints(sim, 50.0, 41, 20.0, fell=False)) == 41
    # a fall on the very first step: nothing executed
    assert executed_keypoints(_linear_sim(1), 50.0, 41, 20.0, fell=True).shape == (0, 15, 3)
    with pytest.raises(MotionGenError, match="sim keypoints"):
        executed_keypoints(np.zeros((5, 14, 3)), 50.0, 4)


def test_tracking_error_over_the_executed_frames():
    gen = np.zeros((10, 15, 3), dtype=np.float32)
    gen[5:] = 7.0  # frames after the fall do not count
    ex = np.zeros((5, 15, 3), dtype=np.float32)
    ex[..., 2] = 0.1
    assert tracking_error(ex, gen) == pytest.approx(0.1, abs=1e-6)
    assert tracking_error(np.zeros((0, 15, 3)), gen) is None


@pytest.mark.parametrize("argv, message", [
    (["--executed"], "--executed needs --models"),
    (["--models", "m", "--executed", "--repeats", "2", "--executed-repeats", "3"], "--executed-repeats must be in 1..--repeats=2"),
    (["--models", "m", "--executed", "--executed-max-clips", "10"], "--executed-max-clips must be >= --batch-size=32"),
    (["--models", "m", "--executed", "--workers", "0"], "--workers must be >= 1"),
    (["--models", "m", "--executed", "--policy", "/no/such/policy"], "no tracker checkpoint"),
    (["--models", "m", "--batch-size", "2"], "--batch-size must be >= 3"),
])
def test_bad_executed_options_are_one_line_errors(argv, message, capsys, tmp_path):
    from eval.t2m_table import main

    with pytest.raises(SystemExit) as e:  # all checked before the evaluator (which does not exist here) is loaded
        run_script(lambda: main(argv + ["--evaluator", str(tmp_path / "none"), "--out", str(tmp_path / "t")]),
                   "python -m eval.t2m_table")
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


@pytest.fixture(scope="module")
def tiny_models(tiny_corpus, tmp_path_factory):
    """A tiny LM (+ VQ-VAE) and an untrained small evaluator (the plumbing, not the numbers, is tested here)."""
    import torch

    from eval.evaluator import Evaluator, EvaluatorConfig, TextMotionModel
    from lm_testing import train_tiny

    root = tmp_path_factory.mktemp("t2m_executed")
    lm = train_tiny(root, tiny_corpus, lm_steps=10)[1]
    torch.manual_seed(0)
    ev = Evaluator(TextMotionModel(EvaluatorConfig(embed_dim=16, motion_width=16, motion_hidden=16, text_hidden=32,
                                                   dropout=0.0)))
    ev.save_pretrained(root / "evaluator")
    return lm, root / "evaluator"


def test_tiny_executed_rows(tiny_corpus, tiny_models, tmp_path, capsys):
    from eval.t2m_table import EXECUTED_COLUMNS, TABLE1_COLUMNS, main

    lm, ev = tiny_models
    out = tmp_path / "table1"
    argv = ["--models", str(lm), "--names", "tiny", "--evaluator", str(ev), "--corpus", str(tiny_corpus),
            "--out", str(out), "--repeats", "2", "--mm-samples", "0", "--batch-size", "4", "--max-steps", "3",
            "--executed", "--executed-max-clips", "4", "--executed-repeats", "1", "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    capsys.readouterr()
    names = ["Real", "tiny", "Real (executed)", "tiny (executed)"]
    cols = TABLE1_COLUMNS + EXECUTED_COLUMNS
    # Markdown: the executed row beside the kinematic one, with the two physics columns
    md = out.with_suffix(".md").read_text()
    table = [ln for ln in md.splitlines() if ln.startswith("| ")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert header[-2:] == ["Fall rate ↓", "Track. err (m) ↓"] and len(header) == 1 + len(cols)
    assert [ln.split("|")[1].strip() for ln in table[1:]] == names
    cells = {ln.split("|")[1].strip(): [c.strip() for c in ln.strip("|").split("|")[1:]] for ln in table[1:]}
    assert cells["tiny"][-2:] == ["-", "-"]  # kinematic rows have no physics
    assert cells["tiny (executed)"][-2].strip("*").endswith("± –")  # one executed repetition: no interval
    assert "After a fall: only what was executed is scored" in md and "Real (executed): the real test motions" in md
    assert cells["Real (executed)"][-2].strip("*").endswith("± –") and cells["Real"][-2:] == ["-", "-"]
    # CSV: every column, the physics ones filled for the executed row only
    rows = {r["name"]: r for r in csv.DictReader(out.with_suffix(".csv").open())}
    assert list(rows) == names
    ex = rows["tiny (executed)"]
    assert 0.0 <= float(ex["fall_rate_mean"]) <= 1.0 and ex["fall_rate_ci"] == ""
    assert math.isfinite(float(ex["tracking_error_m_mean"])) and 0.0 <= float(ex["tracking_error_m_mean"]) < 1.0
    assert rows["tiny"]["fall_rate_mean"] == ""
    # JSON: metrics, the same motions scored kinematically, one record per executed motion
    js = json.loads(out.with_suffix(".json").read_text())
    row = next(r for r in js["rows"] if r["name"] == "tiny (executed)")
    assert row["mode"] == "executed" and [c["key"] for c in js["columns"]] == [c.key for c in cols]
    m = row["metrics"]
    assert m["fall_rate"]["ci"] is None and m["tracking_error_m"]["ci"] is None
    c = row["counts"]
    assert c["executed"] == 4 and c["repeats"] == 1 and 0 <= c["falls"] <= 4
    assert c["fall_rate_wilson"]["n"] == 4 and m["fall_rate"]["mean"] == pytest.approx(c["falls"] / 4)
    if c["unscored"] < 3:  # enough executed motions for the quality columns
        assert math.isfinite(m["fid"]["mean"]) and 0.0 <= m["top1"]["mean"] <= 1.0 and m["skeleton"]["mean"] > 0
    kin = row["kinematic_same_clips"]
    assert kin["top1"] is not None and math.isfinite(kin["fid"]["mean"])
    clips = js["meta"]["executed"]["clips"]
    assert len(clips) == 4 and len(set(clips)) == 4 and all(0 <= i < 9 for i in clips)
    recs = row["clips"]
    assert [r["clip"] for r in recs] == clips
    for r in recs:
        assert 1 <= r["frames"] <= 12 and 0 <= r["executed_frames"] <= r["frames"]
        assert r["fell"] or r["executed_frames"] == r["frames"]  # only a fall shortens what is scored
        assert (r["fall_time_s"] is None) == (not r["fell"])
        assert r["tracking_error_m"] is None or 0.0 <= r["tracking_error_m"] < 1.0
        assert math.isfinite(r["retarget_error_m"]) and isinstance(r["text"], str)
    # the real motions went through the same path, on the same clips
    real = next(r for r in js["rows"] if r["name"] == "Real (executed)")
    assert [r["clip"] for r in real["clips"]] == clips and real["counts"]["executed"] == 4
    assert all(r["tracking_error_m"] is None or 0.0 <= r["tracking_error_m"] < 1.0 for r in real["clips"])
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


def test_retarget_pool_gives_what_one_process_gives(tiny_corpus):
    from eval.executed import retarget_motions, retarget_pool
    from motiongen.data.schema import load_corpus

    kps = [np.asarray(k, dtype=np.float32)[:12] for k in load_corpus(tiny_corpus)["test"]["keypoints"][:3]]
    here = retarget_motions(kps)
    with retarget_pool(2) as pool:
        there = retarget_motions(kps, pool=pool)
    assert len(here) == len(there) == 3
    for a, b in zip(here, there):
        for x, y in zip(a[:3], b[:3]):
            assert x.dtype == y.dtype == np.float32
            np.testing.assert_array_equal(x, y)
        assert a[3] == b[3] and 0 <= a[3] < 0.05
    assert retarget_pool(1) is None
