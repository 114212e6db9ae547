"""eval/style_check.py: the kinematic statistics, the real data's direction per style, and the model's, on
motions written here (no corpus, no checkpoint)."""
import numpy as np
import pytest

from eval.style_check import model_effects, prompts, real_effects, score, statistics
from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import KP


def walk(speed: float, T: int = 60, height: float = 0.75, swing: float = 0.1) -> np.ndarray:
    """A stick figure gliding forward at `speed` m/s (20 fps), hands swinging up and down by `swing` m."""
    t = np.arange(T) / 20.0
    kp = np.zeros((T, 15, 3))
    kp[:, :, 0] = speed * t[:, None]
    kp[:, :, 2] = height
    kp[:, KP["left_hand"], 2] += swing * np.sin(2 * np.pi * t)
    kp[:, KP["right_hand"], 2] -= swing * np.sin(2 * np.pi * t)
    return kp


def test_statistics_measure_speed_height_and_hand_range():
    s = statistics(walk(1.2, height=0.7, swing=0.1))
    assert s["pelvis_speed"] == pytest.approx(1.2, rel=1e-6)
    assert s["pelvis_height"] == pytest.approx(0.7)
    assert 0.15 < s["hand_range"] < 0.2  # 5th to 95th percentile of a +-0.1 m sine
    assert statistics(walk(0.5, swing=0.3))["limb_speed"] > statistics(walk(0.5, swing=0.1))["limb_speed"]
    with pytest.raises(MotionGenError, match="shape"):
        statistics(np.zeros((10, 14, 3)))


def _rows():
    rng = np.random.default_rng(0)
    rows = []
    for a in ("walk", "run"):
        base = 1.0 if a == "walk" else 2.5
        rows += [(a, "normal", statistics(walk(base + 0.05 * rng.standard_normal()))) for _ in range(6)]
        rows += [(a, "elderly", statistics(walk(0.6 * base + 0.05 * rng.standard_normal(), height=0.74)))
                 for _ in range(6)]
        rows += [(a, "feminine", statistics(walk(base + 0.05 * rng.standard_normal()))) for _ in range(2)]
    return rows


def test_real_effects_find_the_direction_and_leave_out_small_styles():
    real = real_effects(_rows(), min_clips=10)
    assert set(real["styles"]) == {"elderly"}  # feminine has 4 clips
    e = real["styles"]["elderly"]
    assert e["clips"] == 12 and e["actions"] == {"walk": 6, "run": 6}
    assert e["d_real"]["pelvis_speed"] < -0.5
    res = score(real, {"elderly": {"pelvis_speed": -0.4, "limb_speed": 0, "pelvis_height": 0, "hand_range": 0}}, 0.3)
    assert res["styles"]["elderly"]["statistic"] == "pelvis_speed" and res["all_pass"]
    res = score(real, {"elderly": {"pelvis_speed": 0.4, "limb_speed": 0, "pelvis_height": 0, "hand_range": 0}}, 0.3)
    assert not res["all_pass"] and res["styles"]["elderly"]["pass"] is False
    # the right sign by a hair is not a measurable change
    res = score(real, {"elderly": {"pelvis_speed": -0.05, "limb_speed": 0, "pelvis_height": 0, "hand_range": 0}}, 0.3)
    assert res["styles"]["elderly"]["pass"] is False


def test_prompts_say_the_style_and_normal_leaves_it_out():
    assert all("elderly" in t or "old" in t for t in prompts("walk", "elderly"))
    assert prompts("walk", "normal") and not any("normal" in t or "  " in t for t in prompts("walk", "normal"))


class _SlowWhenOld:
    """A stand-in generator: walks at 1 m/s, at 0.5 m/s when the text is about an old person."""

    def generate_batch(self, texts, seed=0, **kw):
        return [walk(0.5 if ("elderly" in t or "old" in t) else 1.0) for t in texts]


def test_model_effects_read_the_generated_motions():
    real = real_effects(_rows(), min_clips=10)
    model = model_effects(_SlowWhenOld(), real, seeds=2)
    assert model["elderly"]["pelvis_speed"] < 0 and model["elderly"]["pelvis_height"] == 0
    assert score(real, model, 0.3)["all_pass"]
