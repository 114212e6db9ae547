"""Left/right check: does a command that names a side get its motion on that side?

    python -m eval.side_check --lm checkpoints/lm2-r0 --seeds 5 --out eval/results/side_check_lm2-r0.json
    python -m eval.side_check --validate-corpus data/corpus --out eval/results/side_check_corpus.json
    python -m eval.side_check --validate-corpus data/corpus --vqvae checkpoints/vqvae --out eval/results/side_check_corpus_vq.json

Families and commands: `COMMANDS` (turn, wave, raise, kick, side step, lunge; several phrasings each, every one
said for the left and for the right side). Each command is generated with `--seeds` seeds from the stand pose as one
step (`MotionGenerator.generate_batch`, the checkpoint's own sampling unless a sampling flag is given), and every
sample gets one outcome: `stated` (the action on the side the command names), `other` (on the other side), `both`
(both sides alike, e.g. both arms up) or `not_done` (no such action).

The judge is a set of kinematic heuristics on the keypoints, independent of the LM, of the 1-NN category judge and
of the texts (`judge_side`). Every motion is first put in its start-facing frame (`canonicalize`: frame 0's pelvis
at the origin, facing +x; z up, +y is the body's left, as in motiongen/core/skeleton.py and
motiongen/data/motions.py's SIGN; heading from the hip axis, motiongen/core/geometry.py, so a left turn is a
*positive* yaw change):

- turn: net change of the pelvis heading, last 3 frames against the first 3; done if |change| >= 20 degrees;
  positive = left.
- wave, raise: how far each hand rises (height over the pelvis: 95th percentile over the frames minus its lowest,
  so a clip that starts with the arm already up still counts); done if the higher hand rises >= 0.2 m; that hand's
  side, or `both` when the lower one rises >= 0.6 x as much.
- kick: per foot, the largest forward + upward excursion of the ankle from its rearmost and lowest position; done
  if the larger one is >= 0.15 m with >= 5 cm of lift; that foot, or `both` when the other foot's is >= 0.6 x as
  much (a jump, a walk).
- side step: net lateral displacement of the pelvis (last 3 frames); done if >= 8 cm; +y = left.
- lunge: which foot steps forward (largest forward excursion of the ankle); done if >= 12 cm; `both` as for kick.

`--validate-corpus` runs the same judge on the corpus's own clips of the side categories (wave_left/right,
raise_left/right_arm, turn_left/right, side_step_left/right; kick and lunge, whose side is a script parameter, take
it from the side word of their texts; wave_both / raise_both_arms must come out `both`), so its accuracy there is
the ceiling of the check; with `--vqvae checkpoints/vqvae` the clips are judged after an encode-decode round trip
(what a generated motion goes through). Prints one JSON object.

`--texts-from CORPUS --split val` asks the LM the texts of the corpus's own val clips of the side categories instead
of `COMMANDS`; with `--select-side-guidance 0 1 2 3 [--write]` it chooses the side-swapped negative prompt's weight
(`MotionGenerator.sample_codes`, `--side-guidance`) on them and stores it in the checkpoint, so the check itself stays
held out:

    python -m eval.side_check --lm state/lm3-side --texts-from data/combined3 --split val --seeds 3 \
        --select-side-guidance 0 1 2 3 --write
"""
from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.skeleton import KP

ROOT = Path(__file__).resolve().parents[1]
SIDES = ("left", "right")
OUTCOMES = ("stated", "other", "both", "not_done")

# Thresholds of the heuristics (see the module docstring); the corpus's own clips clear them by a wide margin.
TURN_MIN_DEG = 20.0
ARM_MIN_RISE = 0.20
FOOT_MIN_KICK, FOOT_MIN_LIFT = 0.15, 0.05
SIDE_STEP_MIN = 0.08
LUNGE_MIN_STEP = 0.12
BOTH_RATIO = 0.6

# Commands per family, written once with {side}; each is asked for both sides. Mixed registers (imperative,
# third person, terse), template-like and not: "make a left turn", "kick with your left leg as hard as you can".
COMMANDS: dict[str, list[str]] = {
    "turn": ["turn {side}", "turn around to the {side}", "turn 90 degrees to your {side}", "rotate to the {side}",
             "make a {side} turn", "a person turns to the {side}"],
    "wave": ["wave your {side} hand", "wave with the {side} hand", "say hi with your {side} hand",
             "the person waves with the {side} arm", "wave hello using your {side} hand"],
    "raise": ["raise your {side} arm", "raise your {side} arm up high", "lift your {side} hand over your head",
              "put your {side} hand up", "a person raises the {side} arm"],
    "kick": ["kick with your {side} leg", "kick with the {side} foot", "do a {side} kick",
             "a person kicks forward with the {side} foot", "kick the ball with your {side} foot"],
    "side_step": ["side step to the {side}", "step sideways to your {side}", "take two steps to the {side} side",
                  "shuffle {side}", "a person side-steps to the {side}"],
    "lunge": ["lunge forward with your {side} leg", "do a {side} lunge", "step forward into a lunge with the {side} foot",
              "a person lunges on the {side} leg", "lunge with your {side} foot"],
}
# The corpus categories whose side a family's judge is checked on (kick, lunge: the side is in the texts).
CORPUS_CATEGORIES = {
    "turn": {"turn_left": "left", "turn_right": "right"},
    "wave": {"wave_left": "left", "wave_right": "right", "wave_both": "both"},
    "raise": {"raise_left_arm": "left", "raise_right_arm": "right", "raise_both_arms": "both"},
    "kick": {"kick": None},
    "side_step": {"side_step_left": "left", "side_step_right": "right"},
    "lunge": {"lunge": None},
}


# ------------------------------------------------------------------------------------------------ the judge
def _start_frame(kp) -> np.ndarray:
    from motiongen.core.geometry import canonicalize

    return canonicalize(np.asarray(kp, dtype=np.float64))[0].astype(np.float64)


def _pick(a: float, b: float, minimum: float, names=SIDES) -> str:
    """The side of the larger score of (left a, right b), `both` when the smaller is >= BOTH_RATIO of it, or
    `none` when the larger is below `minimum`."""
    hi, lo = max(a, b), min(a, b)
    if hi < minimum:
        return "none"
    if lo >= BOTH_RATIO * hi:
        return "both"
    return names[0] if a > b else names[1]


def side_measures(family: str, kp) -> dict:
    """The raw numbers the judge reads for `family` (metres, degrees), for the report."""
    from motiongen.core.geometry import heading

    c = _start_frame(kp)
    n = min(3, len(c))
    if family == "turn":
        yaw = np.unwrap(heading(c))
        return {"yaw_change_deg": float(np.rad2deg(yaw[-n:].mean() - yaw[:n].mean()))}
    if family in ("wave", "raise"):
        rel = {s: c[:, KP[f"{s}_hand"], 2] - c[:, KP["pelvis"], 2] for s in SIDES}
        return {f"{s}_hand_rise_m": float(np.percentile(rel[s], 95) - rel[s].min()) for s in SIDES}
    if family in ("kick", "lunge"):
        out = {}
        for s in SIDES:
            d = c[:, KP[f"{s}_ankle"]] - c[:, KP[f"{s}_ankle"]].min(0)
            out[f"{s}_foot_forward_m"] = float(d[:, 0].max())
            out[f"{s}_foot_lift_m"] = float(d[:, 2].max())
            out[f"{s}_foot_kick_m"] = float((d[:, 0] + d[:, 2]).max())
        return out
    if family == "side_step":
        p = c[:, KP["pelvis"]]
        return {"lateral_m": float(p[-n:, 1].mean() - p[0, 1]), "forward_m": float(p[-n:, 0].mean() - p[0, 0])}
    raise ValueError(f"unknown family {family!r} (known: {', '.join(COMMANDS)})")


def judge_side(family: str, kp) -> str:
    """'left', 'right', 'both' or 'none' (the action is not there) for one motion (T, 15, 3), any placement."""
    m = side_measures(family, kp)
    if family == "turn":
        d = m["yaw_change_deg"]
        return "none" if abs(d) < TURN_MIN_DEG else ("left" if d > 0 else "right")
    if family in ("wave", "raise"):
        return _pick(m["left_hand_rise_m"], m["right_hand_rise_m"], ARM_MIN_RISE)
    if family == "kick":
        if max(m["left_foot_lift_m"], m["right_foot_lift_m"]) < FOOT_MIN_LIFT:
            return "none"
        return _pick(m["left_foot_kick_m"], m["right_foot_kick_m"], FOOT_MIN_KICK)
    if family == "lunge":
        return _pick(m["left_foot_forward_m"], m["right_foot_forward_m"], LUNGE_MIN_STEP)
    if family == "side_step":
        d = m["lateral_m"]
        return "none" if abs(d) < SIDE_STEP_MIN else ("left" if d > 0 else "right")
    raise ValueError(f"unknown family {family!r}")


def outcome(stated: str, judged: str) -> str:
    """One sample's outcome for a command naming `stated` ('left' / 'right') judged `judged`."""
    if judged == "none":
        return "not_done"
    if judged == "both":
        return "both"
    return "stated" if judged == stated else "other"


_SIDE_RE = re.compile(r"\b(left|right)\b")


def text_side(text: str) -> str | None:
    """The side a text names ('left' / 'right'), None if it names none, 'both' if it names both."""
    found = set(_SIDE_RE.findall(str(text).lower().replace("-", " ")))
    return None if not found else (found.pop() if len(found) == 1 else "both")


def commands(families=None) -> list[tuple[str, str, str]]:
    """(family, side, text) of every command of `families` (default all), left then right per phrasing."""
    out = []
    for fam in families or COMMANDS:
        for tpl in COMMANDS[fam]:
            out += [(fam, s, tpl.format(side=s)) for s in SIDES]
    return out


def tally(rows) -> dict:
    """rows of (family, outcome) -> per family and overall counts and rates."""
    per: dict[str, dict] = {}
    for fam, out in rows:
        d = per.setdefault(fam, {o: 0 for o in OUTCOMES})
        d[out] += 1
    for d in per.values():
        n = sum(d[o] for o in OUTCOMES)
        d.update(n=n, stated_rate=round(d["stated"] / max(n, 1), 4))
    total = {o: sum(d[o] for d in per.values()) for o in OUTCOMES}
    n = sum(total.values())
    total.update(n=n, stated_rate=round(total["stated"] / max(n, 1), 4))
    return {"per_family": per, "total": total}


# ------------------------------------------------------------------------------------------------ corpus check
def validate_corpus(corpus, split: str = "test", max_per_category: int = 0, families=None, vqvae=None) -> dict:
    """The judge on the corpus's own clips of the side categories (see the module docstring). A kick / lunge clip
    counts if its texts name exactly one side (the clip's side); the texts' side words are also checked against
    each other (`mixed_text_sides`: clips whose texts name both sides). With `vqvae`, every clip is judged after a
    round trip through that VQ-VAE (encoded and decoded, as a generated motion is)."""
    from motiongen.data.schema import load_corpus

    vq = None
    if vqvae:
        from tokenizer_vqvae import MotionVQVAE

        vq = MotionVQVAE.from_pretrained(vqvae)

    ds = load_corpus(corpus)[split]
    cats = [str(c) for c in ds["category"]]
    texts = ds["texts"]
    ids = ds["id"]
    per: dict[str, dict] = {}
    misses = []
    mixed = 0
    for fam in families or COMMANDS:
        for cat, truth in CORPUS_CATEGORIES[fam].items():
            idx = [i for i, c in enumerate(cats) if c == cat]
            if max_per_category:
                idx = idx[:max_per_category]
            if not idx:
                continue
            kps = [np.asarray(k, dtype=np.float32) for k in ds.select(idx)["keypoints"]]
            if vq is not None:
                kps = vq.decode_batch(vq.encode_batch(kps))
            for i, kp in zip(idx, kps):
                want = truth
                if want is None:
                    sides = {text_side(t) for t in texts[i]} - {None}
                    if len(sides) != 1 or "both" in sides:
                        mixed += len(sides) > 1 or "both" in sides
                        continue
                    want = sides.pop()
                got = judge_side(fam, kp)
                d = per.setdefault(fam, {"clips": 0, "correct": 0})
                d["clips"] += 1
                d["correct"] += got == want
                if got != want:
                    misses.append({"id": str(ids[i]), "category": cat,
                                   "expected": want, "judged": got,
                                   **{k: round(v, 3) for k, v in side_measures(fam, kp).items()}})
    for d in per.values():
        d["accuracy"] = round(d["correct"] / max(d["clips"], 1), 4)
    n = sum(d["clips"] for d in per.values())
    ok = sum(d["correct"] for d in per.values())
    return {"corpus": str(corpus), "split": split, "vq_round_trip": str(vqvae) if vqvae else None, "clips": n,
            "accuracy": round(ok / max(n, 1), 4),
            "per_family": per, "mixed_text_sides": mixed, "misses": misses[:40]}


# ------------------------------------------------------------------------------------------------ LM check
def corpus_commands(corpus, split: str = "val", families=None, max_per_category: int = 0) -> list:
    """(family, side, text) from the corpus's own clips of the one-sided side categories (CORPUS_CATEGORIES;
    kick / lunge by their texts' side word): per clip, its first text that names that side and no other. The val
    split's texts choose sampling settings (e.g. --side-guidance) without looking at COMMANDS, the check's own
    held-out commands."""
    from motiongen.data.schema import load_corpus

    ds = load_corpus(corpus)[split]
    cats = [str(c) for c in ds["category"]]
    texts = ds["texts"]
    out = []
    for fam in families or COMMANDS:
        for cat, truth in CORPUS_CATEGORIES[fam].items():
            if truth == "both":
                continue
            idx = [i for i, c in enumerate(cats) if c == cat]
            if max_per_category:
                idx = idx[:max_per_category]
            for i in idx:
                pick = next((t for t in texts[i] if text_side(t) in SIDES and (truth is None or text_side(t) == truth)),
                            None)
                if pick is not None:
                    out.append((fam, text_side(pick), pick))
    if not out:
        raise MotionGenError(f"{corpus} {split}: no clips of the side categories")
    return out


def run_lm(gen, seeds: int, families=None, seed0: int = 0, batch_size: int = 64, cmds=None, **sampling) -> dict:
    """Generate every command (default: COMMANDS) with `seeds` seeds and judge it. Returns the tally and one row
    per command."""
    cmds = commands(families) if cmds is None else cmds
    texts = [t for _, _, t in cmds]
    judged = [[None] * seeds for _ in cmds]
    measures = [[None] * seeds for _ in cmds]
    for k in range(seeds):
        for s in range(0, len(texts), batch_size):
            motions = gen.generate_batch(texts[s:s + batch_size], seed=seed0 + 1000 * k + s, **sampling)
            for j, m in enumerate(motions):
                fam = cmds[s + j][0]
                judged[s + j][k] = judge_side(fam, m)
                measures[s + j][k] = {a: round(b, 3) for a, b in side_measures(fam, m).items()}
    rows, per_cmd = [], []
    for (fam, side, text), js, ms in zip(cmds, judged, measures):
        outs = [outcome(side, j) for j in js]
        rows += [(fam, o) for o in outs]
        per_cmd.append({"family": fam, "side": side, "text": text, "outcomes": outs, "measures": ms})
    return {**tally(rows), "commands": per_cmd}


def select_side_guidance(gen, args, cmds, kw) -> dict:
    """Every weight of --select-side-guidance on the val texts; the winner by stated - other (ties: smaller)."""
    import json

    from motiongen.core.io import write_atomic_file

    grid = []
    for w in args.select_side_guidance:
        r = run_lm(gen, args.seeds, args.families, args.seed, args.batch_size, cmds=cmds, **{**kw, "side_guidance": w})
        grid.append({"side_guidance": w, **{k: r["total"][k] for k in OUTCOMES}, "n": r["total"]["n"],
                     "per_family": r["per_family"]})
        print(f"side_guidance={w}: stated {r['total']['stated']}, other {r['total']['other']} of {r['total']['n']}",
              file=__import__("sys").stderr)
    best = max(grid, key=lambda g: (g["stated"] - g["other"], -g["side_guidance"]))
    res = {"model": str(args.lm), "seeds": args.seeds, "commands_from": f"{args.texts_from} {args.split}",
           "rule": "most stated - other, ties: the smaller weight", "grid": grid,
           "chosen_side_guidance": best["side_guidance"],
           "sampling": gen.resolve_sampling(**{k: v for k, v in kw.items() if k != "greedy"})}
    if args.write:
        meta_path = Path(args.lm) / "motiongen.json"
        meta = json.loads(meta_path.read_text())
        meta["generation"] = {**(meta.get("generation") or {}), "side_guidance": best["side_guidance"]}
        meta["side_guidance_selected_by"] = (f"python -m eval.side_check --select-side-guidance (texts of "
                                             f"{args.texts_from} {args.split}, {res['rule']})")
        write_atomic_file(meta_path, json.dumps(meta, indent=2) + "\n")
    return res


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.side_check", description=__doc__.split("\n")[0])
    from motiongen.apps.generate import add_sampling_arguments, sampling_kwargs, use_text_bank

    p.add_argument("--lm", help="LM checkpoint folder (e.g. checkpoints/lm2-r0)")
    p.add_argument("--vqvae", help="default: the VQ-VAE the LM names; with --validate-corpus: judge the clips after "
                   "a round trip through this VQ-VAE")
    p.add_argument("--seeds", type=int, default=5, help="samples per command (default 5)")
    p.add_argument("--seed", type=int, default=0, help="first seed")
    p.add_argument("--families", nargs="+", choices=list(COMMANDS), help="default: all")
    p.add_argument("--validate-corpus", metavar="CORPUS", help="judge the corpus's own side clips instead of an LM")
    p.add_argument("--split", default="test", help="with --validate-corpus (default test)")
    p.add_argument("--max-per-category", type=int, default=0, help="with --validate-corpus or --texts-from (0 = all "
                   "clips)")
    p.add_argument("--texts-from", metavar="CORPUS", help="with --lm: the commands are the texts of the corpus's own "
                   "side clips in --split (give --split val to choose sampling), not the check's COMMANDS")
    p.add_argument("--select-side-guidance", type=float, nargs="+", metavar="W",
                   help="with --lm and --texts-from ... --split val: run every weight W of --side-guidance and pick the "
                        "one with the most samples on the stated side minus those on the other (ties: the smaller W)")
    p.add_argument("--write", action="store_true", help="with --select-side-guidance: store the chosen weight in the "
                   "LM's motiongen.json (\"generation\": side_guidance), which motiongen generate uses")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", help="also write the JSON here")
    add_sampling_arguments(p)
    from eval.lm_category_check import parse_check_arguments
    from motiongen.core.io import print_json

    args = parse_check_arguments(p, argv)
    if bool(args.lm) == bool(args.validate_corpus):
        raise MotionGenError("give either --lm or --validate-corpus")
    t0 = time.time()
    if args.validate_corpus:
        res = validate_corpus(args.validate_corpus, args.split, args.max_per_category, args.families,
                              args.vqvae)
    else:
        import torch

        from motiongen.apps.generate import MotionGenerator

        torch.set_num_threads(args.threads)
        gen = MotionGenerator.from_pretrained(args.lm, args.vqvae)
        use_text_bank(gen, args)
        kw = sampling_kwargs(args)
        used = gen.resolve_sampling(**{k: v for k, v in kw.items() if k != "greedy"})
        cmds = (corpus_commands(args.texts_from, args.split, args.families, args.max_per_category)
                if args.texts_from else None)
        if args.select_side_guidance:
            if not args.texts_from or args.split == "test":
                raise MotionGenError("--select-side-guidance chooses on held-out texts: give --texts-from CORPUS "
                                     "--split val (never the test split or the check's own COMMANDS)")
            res = select_side_guidance(gen, args, cmds, kw)
            res["total_s"] = round(time.time() - t0, 1)
            print_json(res, args.out)
            return res
        res = {"model": str(args.lm), "seeds": args.seeds,
               "commands_from": f"{args.texts_from} {args.split}" if args.texts_from else "COMMANDS",
               **run_lm(gen, args.seeds, args.families, args.seed, args.batch_size, cmds=cmds, **kw),
               "sampling": {**used, "greedy": bool(args.greedy), "seed": args.seed}}
    res["judge"] = "kinematic heuristics in the start-facing frame (eval/side_check.py docstring)"
    res["total_s"] = round(time.time() - t0, 1)
    print_json(res, args.out)
    return res


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.side_check")
