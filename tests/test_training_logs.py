import json

import numpy as np

from motiongen.grpo.training_logs import checkpoint_before, detect_surge, plot_curves, read_jsonl


def _rows(n=60, surge_at=None, kl_jump=True):
    rng = np.random.default_rng(0)
    rows = []
    for s in range(1, n + 1):
        r = 0.01 * s + 0.02 * rng.standard_normal()
        kl = 0.01 + 0.001 * rng.standard_normal()
        length = 100 + rng.standard_normal()
        if surge_at is not None and s >= surge_at:
            r += 3.0
            if kl_jump:
                kl += 0.5
                length -= 60
        rows.append({"step": s, "reward": r, "kl": kl, "completions/mean_length": length})
    return rows


def test_surge_found_with_kl_jump():
    surge = detect_surge(_rows(surge_at=40))
    assert surge.step == 40
    assert "kl" in surge.reason


def test_no_surge_on_gentle_rise_or_without_side_signal():
    assert detect_surge(_rows()).step is None
    # the reward jumps but neither KL nor length moves: not the hacking signature
    assert detect_surge(_rows(surge_at=40, kl_jump=False)).step is None


def test_checkpoint_before_and_io(tmp_path):
    for s in (10, 20, 30, 45):
        (tmp_path / f"checkpoint-{s}").mkdir()
    assert checkpoint_before(tmp_path, 40).name == "checkpoint-30"
    assert checkpoint_before(tmp_path, None).name == "checkpoint-45"
    assert checkpoint_before(tmp_path, 5) is None
    log = tmp_path / "log.jsonl"
    log.write_text("\n".join(json.dumps(r) for r in _rows(20)) + "\n{broken")
    rows = read_jsonl(log)
    assert len(rows) == 20
    out = plot_curves(rows, ["reward", "kl", "completions/mean_length", "missing"], tmp_path / "c.png", mark_step=10)
    assert out.stat().st_size > 1000
