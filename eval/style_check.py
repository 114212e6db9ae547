"""Style check: does a style word ("elderly", "exhausted", "energetic", ...) change the motion the way it changes
real human motion?

    python -m eval.style_check --lm state/lm3-r0 --real data/bandai_g1 --seeds 5 --out eval/results/style_check_lm3-r0.json
    python -m eval.style_check --real data/bandai_g1 --out eval/results/style_check_real.json    (the real data alone)

Kinematic statistics of a motion (T, 15, 3) at 20 fps (`STATISTICS`): pelvis speed (horizontal, m/s), limb speed
(hands and ankles relative to the pelvis, m/s), pelvis height (m) and hand range (how far the hands travel up and
down over the pelvis, m).

The real data's direction, from the real corpus's train split (`real_effects`): for every style with at least
`--min-clips` clips, each statistic's difference from the "normal" clips of the same action, in units of that
action's spread (standard deviation over its clips), averaged over the style's clips -> d_real. A style's
statistic is the one with the largest |d_real|, chosen from the real data alone before any model is looked at;
it is scored when |d_real| >= `--min-effect` (a style the data shows no clear effect of is reported, not scored).

The model's (`model_effects`): every action the style has real clips of is generated `--seeds` times from the stand
pose, phrased with the style ("an elderly person walks forward", "walk forward like an elderly person", ...; the
corpus's own phrasings, real_texts.ACTIONS / STYLES) and without ("a person walks forward", "walk forward"), and
d_model is the same standardised difference (units of the real action's spread). The style passes when d_model has
d_real's sign on its statistic and is at least `--min-model-effect` (0.2 spreads) away from zero. Prints one JSON object (per style: d_real, d_model for every statistic, clips,
pass).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import KP

FPS = 20.0
_HANDS = [KP["left_hand"], KP["right_hand"]]
_LIMBS = [KP["left_hand"], KP["right_hand"], KP["left_ankle"], KP["right_ankle"]]


def pelvis_speed(kp: np.ndarray) -> float:
    v = np.diff(kp[:, KP["pelvis"], :2], axis=0) * FPS
    return float(np.linalg.norm(v, axis=-1).mean())


def limb_speed(kp: np.ndarray) -> float:
    rel = kp[:, _LIMBS] - kp[:, KP["pelvis"]][:, None]
    return float(np.linalg.norm(np.diff(rel, axis=0) * FPS, axis=-1).mean())


def pelvis_height(kp: np.ndarray) -> float:
    return float(kp[:, KP["pelvis"], 2].mean())


def hand_range(kp: np.ndarray) -> float:
    h = kp[:, _HANDS, 2] - kp[:, KP["pelvis"], 2][:, None]
    return float((np.percentile(h, 95, axis=0) - np.percentile(h, 5, axis=0)).mean())


STATISTICS = {"pelvis_speed": pelvis_speed, "limb_speed": limb_speed, "pelvis_height": pelvis_height,
              "hand_range": hand_range}


def statistics(kp) -> dict[str, float]:
    kp = np.asarray(kp, dtype=np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (15, 3) or len(kp) < 2:
        raise MotionGenError(f"style statistics need a motion of shape (T >= 2, 15, 3), got {kp.shape}")
    return {k: f(kp) for k, f in STATISTICS.items()}


def action_of(category: str) -> str:
    """Real-corpus category ("bvh-walk-turn-left") -> its action ("walk-turn-left")."""
    return category.split("-", 1)[1] if category.startswith("bvh-") else category


def real_effects(rows, min_clips: int = 10) -> dict:
    """rows: (action, style, stats dict) per real clip -> {"spread": {action: {stat: std}}, "normal": {action:
    {stat: mean}}, "styles": {style: {"clips", "actions", "d_real": {stat: d}}}} over the actions that have
    normal clips (at least 2, so that a spread exists)."""
    by_action: dict[str, list] = {}
    for a, s, st in rows:
        by_action.setdefault(a, []).append((s, st))
    normal, spread = {}, {}
    for a, items in by_action.items():
        norm = [st for s, st in items if s == "normal"]
        if not norm or len(items) < 2:
            continue
        normal[a] = {k: float(np.mean([st[k] for st in norm])) for k in STATISTICS}
        spread[a] = {k: float(max(np.std([st[k] for _, st in items]), 1e-6)) for k in STATISTICS}
    styles: dict[str, dict] = {}
    for a, s, st in rows:
        if s == "normal" or a not in normal:
            continue
        e = styles.setdefault(s, {"clips": 0, "actions": {}, "_d": {k: [] for k in STATISTICS}})
        e["clips"] += 1
        e["actions"][a] = e["actions"].get(a, 0) + 1
        for k in STATISTICS:
            e["_d"][k].append((st[k] - normal[a][k]) / spread[a][k])
    out = {}
    for s, e in sorted(styles.items()):
        if e["clips"] < min_clips:
            continue
        out[s] = {"clips": e["clips"], "actions": dict(sorted(e["actions"].items())),
                  "d_real": {k: round(float(np.mean(v)), 3) for k, v in e["_d"].items()}}
    return {"spread": spread, "normal": normal, "styles": out}


def prompts(action: str, style: str) -> list[str]:
    """The corpus's phrasings of `action` with `style` (third person with the style adjective, the imperative with
    its adverb, the terse tag; "normal" leaves the style unsaid)."""
    from motiongen.data.real_texts import ACTIONS, STYLES
    from motiongen.data.texts import _fill

    third, imper, terse = ACTIONS[action]
    adj, advs, tags = STYLES[style]
    subj = f"{adj} person" if adj else "a person"
    adv = advs[0] if style != "normal" else ""
    tag = tags[0] if style != "normal" else ""
    out = [_fill(third[0], {"subj": subj, "adv": "", "tag": ""}),
           _fill(imper[0], {"subj": subj, "adv": adv, "tag": ""})]
    if tag:
        out.append(_fill(terse[0], {"subj": subj, "adv": "", "tag": tag}))
    return out


def model_effects(gen, real: dict, seeds: int, seed0: int = 0, batch_size: int = 64, **sampling) -> dict:
    """d_model per style and statistic: generated with the style against without, per action (units of the real
    action's spread), averaged over the style's actions."""
    actions = sorted({a for e in real["styles"].values() for a in e["actions"]})
    jobs = [(a, "normal", t) for a in actions for t in prompts(a, "normal")]
    jobs += [(a, s, t) for s, e in real["styles"].items() for a in e["actions"] for t in prompts(a, s)]
    stats: dict[tuple, list] = {}
    texts = [t for _, _, t in jobs]
    for k in range(seeds):
        for i in range(0, len(texts), batch_size):
            for j, m in enumerate(gen.generate_batch(texts[i:i + batch_size], seed=seed0 + 1000 * k + i, **sampling)):
                a, s, _ = jobs[i + j]
                stats.setdefault((a, s), []).append(statistics(m))
    out = {}
    for s, e in real["styles"].items():
        d = {k: [] for k in STATISTICS}
        for a in e["actions"]:
            base = {k: np.mean([st[k] for st in stats[(a, "normal")]]) for k in STATISTICS}
            for k in STATISTICS:
                mine = np.mean([st[k] for st in stats[(a, s)]])
                d[k].append((mine - base[k]) / real["spread"][a][k])
        out[s] = {k: round(float(np.mean(v)), 3) for k, v in d.items()}
    return out


def score(real: dict, model: dict | None, min_effect: float, min_model_effect: float = 0.2) -> dict:
    """Per style: its statistic (largest |d_real|), whether it is scored (|d_real| >= min_effect), and with a model
    whether it passes: d_model has d_real's sign and |d_model| >= min_model_effect (measurably, not by the luck
    of a sign near zero)."""
    styles, scored, passed = {}, 0, 0
    for s, e in real["styles"].items():
        stat = max(STATISTICS, key=lambda k: abs(e["d_real"][k]))
        row = {**e, "statistic": stat, "scored": abs(e["d_real"][stat]) >= min_effect}
        if model is not None:
            row["d_model"] = model[s]
            d = model[s][stat]
            row["pass"] = (bool(np.sign(d) == np.sign(e["d_real"][stat]) and abs(d) >= min_model_effect)
                           if row["scored"] else None)
            scored += row["scored"]
            passed += bool(row["pass"])
        styles[s] = row
    out = {"styles": styles}
    if model is not None:
        out.update({"scored": scored, "passed": passed, "all_pass": scored > 0 and passed == scored})
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.style_check", description=__doc__.split("\n")[0])
    from motiongen.apps.generate import add_sampling_arguments, sampling_kwargs, use_text_bank

    p.add_argument("--lm", help="LM checkpoint folder (without: the real data's effects alone)")
    p.add_argument("--vqvae", help="default: the VQ-VAE the LM names")
    p.add_argument("--real", default="data/bandai_g1", help="the real corpus (motiongen data import-bvh)")
    p.add_argument("--split", default="train", help="real split the directions come from (default train)")
    p.add_argument("--min-clips", type=int, default=10, help="styles with fewer real clips are left out")
    p.add_argument("--min-effect", type=float, default=0.3,
                   help="|d_real| (spreads) below which a style's effect is reported, not scored")
    p.add_argument("--min-model-effect", type=float, default=0.2,
                   help="|d_model| (spreads) a passing style needs besides d_real's sign")
    p.add_argument("--seeds", type=int, default=5, help="samples per prompt (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", help="also write the JSON here")
    add_sampling_arguments(p)
    from eval.lm_category_check import parse_check_arguments
    from motiongen.core.io import print_json
    from motiongen.data.schema import load_corpus

    args = parse_check_arguments(p, argv)
    t0 = time.time()
    split = load_corpus(args.real)[args.split]
    rows = [(action_of(c), s, statistics(np.asarray(k)))
            for c, s, k in zip(split["category"], split["style"], split["keypoints"])]
    real = real_effects(rows, args.min_clips)
    model = None
    res = {"real": args.real, "split": args.split, "min_effect": args.min_effect,
           "min_model_effect": args.min_model_effect}
    if args.lm:
        import torch

        from motiongen.apps.generate import MotionGenerator

        torch.set_num_threads(args.threads)
        gen = MotionGenerator.from_pretrained(args.lm, args.vqvae)
        use_text_bank(gen, args)
        kw = sampling_kwargs(args)
        model = model_effects(gen, real, args.seeds, args.seed, args.batch_size, **kw)
        res.update({"model": str(args.lm), "seeds": args.seeds,
                    "sampling": {**gen.resolve_sampling(**{k: v for k, v in kw.items() if k != "greedy"}),
                                 "greedy": bool(args.greedy), "seed": args.seed}})
    res.update(score(real, model, args.min_effect, args.min_model_effect))
    res["total_s"] = round(time.time() - t0, 1)
    print_json(res, args.out)
    return res


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.style_check")
