"""What people write: does an LM follow mocap-style captions that no template produced?

    python -m eval.written_captions --lm checkpoints/lm2-r0 --seeds 2 --out eval/results/written_captions_lm2-r0.json

The captions are eval/data/written_captions.jsonl (eval/data/README.md): evaluation only, never used in training
or to choose a model. Each is generated `--seeds` times from the stand pose as one step (`generate_batch`, the
checkpoint's own sampling unless a flag says otherwise) and judged like eval/lm_category_check.py's single-category
texts: the 1-NN judge over the VQ-decoded training motions (`eval.lm_category_check._load`) must give one of the
caption's `accept` categories. A caption that names a side, in a family eval/side_check.py judges (turn, wave, raise,
kick, side step, lunge), must also have that side by the side judge. Reported: the share of captions followed in
at least one seed and in every seed, overall and per category, with and without the side condition, and for the
captions with typos and those that name a side.

`check_captions` is the set's own check (also a test): every caption's category exists, and no caption equals a
corpus text or can be produced by a corpus template (`template_match`: every template and its `{a|b}`
alternatives, each slot standing for any value the text generator can put there), nor a held-out paraphrase.
"""
from __future__ import annotations

import argparse
import functools
import json
import re
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CAPTIONS = ROOT / "eval" / "data" / "written_captions.jsonl"
# Captions written with a deliberate typo (as annotators make them); reported as their own group.
TYPO_WORDS = ("rigth", "persn", "untill", "peson", "gorund", "squts", "foward", "bakwards", "women turns", "kiks",
              "jums")
# The category -> eval/side_check.py family whose side judge applies.
SIDE_FAMILY = {"wave_left": "wave", "wave_right": "wave", "wave_both": "wave", "raise_left_arm": "raise",
               "raise_right_arm": "raise", "raise_both_arms": "raise", "turn_left": "turn", "turn_right": "turn",
               "side_step_left": "side_step", "side_step_right": "side_step", "kick": "kick", "lunge": "lunge"}


def load_captions(path=CAPTIONS) -> list[dict]:
    """The caption records (the `_header` line skipped)."""
    out = []
    for line in Path(path).read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            if "_header" not in rec:
                out.append(rec)
    return out


def normalize(text: str) -> str:
    """Lowercase words and digits only: "The man, waves." -> "the man waves"."""
    return " ".join(re.findall(r"[a-z0-9]+", str(text).lower()))


@functools.lru_cache(maxsize=1)
def _slot_values() -> dict[str, tuple[str, ...]]:
    """Every value the text generator puts in each template slot (`texts._slots` over many parameter draws;
    numbers as digit patterns)."""
    from motiongen.data import texts as TX

    rng = np.random.default_rng(0)
    vals: dict[str, set] = {}
    sides = ["left", "right", "both", "alternate", None]
    for k in range(3000):
        params = {"side": sides[k % 5], "reps": 1 + k % 6, "steps": 1 + k % 10, "distance": [None, 0.4, 1.7][k % 3],
                  "speed": [None, "slowly", "quickly"][k % 3], "angle": [45, 90, 135, 180][k % 4],
                  "deep": k % 2 == 0, "high": k % 2 == 1, "lifted": ["left", "right"][k % 2],
                  "direction": [None, "forward", "sideways", "up"][k % 4]}
        if k % 7 == 0:
            params["sideways"] = bool(k % 2)
        for key, v in TX._slots(params, rng).items():
            vals.setdefault(key, set()).add(normalize(v))
    return {k: tuple(sorted(v)) for k, v in vals.items()}


def _template_regex(template: str) -> re.Pattern:
    parts = re.split(r"(\{[a-z_]+\})", template)
    values = _slot_values()
    out = []
    for p in parts:
        m = re.fullmatch(r"\{([a-z_]+)\}", p)
        if m:
            vs = [re.sub(r"\d+", r"\\d+", re.escape(v)) for v in values.get(m.group(1), ()) if v]
            out.append(f"(?:{'|'.join(vs)})?" if vs else "(?:[a-z0-9 ]*)")
        else:
            words = normalize(p)
            if words:
                out.append(re.escape(words))
    return re.compile(r"\s*".join(out))


@functools.lru_cache(maxsize=1)
def _templates() -> tuple[tuple[str, re.Pattern], ...]:
    from motiongen.data import texts as TX

    out = []
    for regs in TX.T.values():
        for reg in regs:
            for t in reg:
                for e in TX.expansions(t):
                    out.append((e, _template_regex(e)))
    for t in TX.HELD_OUT.values():
        out.append((t, _template_regex(t)))
    return tuple(out)


def template_match(text: str) -> str | None:
    """The corpus (or held-out) template that can produce `text` (punctuation and case aside), or None."""
    words = normalize(text)
    for t, rx in _templates():
        if rx.fullmatch(words):
            return t
    return None


def check_captions(captions, corpus=None) -> dict:
    """The set's own check (see the module docstring); returns counts and the offending captions."""
    from motiongen.data.motions import CATEGORIES

    bad_cat = [c["text"] for c in captions if c["category"] not in CATEGORIES
               or any(a not in CATEGORIES for a in c["accept"]) or c["category"] not in c["accept"]]
    bad_side = [c["text"] for c in captions if c.get("side") not in (None, "left", "right")]
    templated = {c["text"]: template_match(c["text"]) for c in captions}
    templated = {k: v for k, v in templated.items() if v is not None}
    in_corpus = []
    if corpus is not None:
        from motiongen.data.schema import load_corpus

        dd = load_corpus(corpus)
        seen = {normalize(t) for s in ("train", "val", "test") for ts in dd[s]["texts"] for t in ts}
        in_corpus = [c["text"] for c in captions if normalize(c["text"]) in seen]
    texts = [normalize(c["text"]) for c in captions]
    return {"captions": len(captions), "duplicates": len(texts) - len(set(texts)), "unknown_categories": bad_cat,
            "bad_sides": bad_side, "template_matches": templated, "equal_to_a_corpus_text": in_corpus}


def has_typo(text: str) -> bool:
    return any(w in text.lower() for w in TYPO_WORDS)


def score(gen, judge, captions, seeds: int = 2, seed0: int = 0, batch_size: int = 64, **sampling) -> dict:
    from eval.side_check import judge_side

    texts = [c["text"] for c in captions]
    preds = [[None] * seeds for _ in captions]
    sides = [[None] * seeds for _ in captions]
    for k in range(seeds):
        for s in range(0, len(texts), batch_size):
            motions = gen.generate_batch(texts[s:s + batch_size], seed=seed0 + 1000 * k + s, **sampling)
            for j, (p, m) in enumerate(zip(judge.predict(motions), motions)):
                c = captions[s + j]
                preds[s + j][k] = p
                fam = SIDE_FAMILY.get(c["category"])
                if c.get("side") and fam:
                    sides[s + j][k] = judge_side(fam, m)
    rows = []
    for c, ps, ss in zip(captions, preds, sides):
        cat_ok = [p in c["accept"] for p in ps]
        side_ok = [s is None or s == c["side"] for s in ss]
        rows.append({"text": c["text"], "category": c["category"], "side": c.get("side"), "judged": ps,
                     "judged_side": ss, "category_followed": cat_ok,
                     "followed": [a and b for a, b in zip(cat_ok, side_ok)]})

    def summary(sel, key="followed"):
        f = np.array([r[key] for r in sel], dtype=bool).reshape(len(sel), seeds) if sel else np.zeros((0, seeds), bool)
        return {"captions": len(sel), "at_least_one_seed": round(float(f.any(1).mean()), 4) if sel else None,
                "every_seed": round(float(f.all(1).mean()), 4) if sel else None}

    per_cat = {}
    for cat in sorted({r["category"] for r in rows}):
        sel = [r for r in rows if r["category"] == cat]
        per_cat[cat] = summary(sel)
    return {"followed": summary(rows), "category_only": summary(rows, "category_followed"),
            "captions_with_typos": summary([r for r, c in zip(rows, captions) if has_typo(c["text"])]),
            "captions_naming_a_side": summary([r for r in rows if r["side"]]),
            "per_category": per_cat, "captions": rows}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m eval.written_captions", description=__doc__.split("\n")[0])
    from motiongen.apps.generate import add_sampling_arguments, sampling_kwargs, use_text_bank

    p.add_argument("--lm", help="LM checkpoint folder (e.g. checkpoints/lm2-r0)")
    p.add_argument("--vqvae", help="default: the VQ-VAE the LM names")
    p.add_argument("--captions", default=str(CAPTIONS))
    p.add_argument("--corpus", default="data/corpus", help="the judge's training motions (and the exact-match check)")
    p.add_argument("--cache-dir", default=str(ROOT / "runs" / "lm_cache"))
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--check-only", action="store_true", help="only check the caption set (no LM)")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", help="also write the JSON here")
    add_sampling_arguments(p)
    from eval.lm_category_check import parse_check_arguments
    from motiongen.core.errors import MotionGenError
    from motiongen.core.io import print_json

    args = parse_check_arguments(p, argv)
    if not args.check_only and not args.lm:
        raise MotionGenError("give --lm (or --check-only)")
    t0 = time.time()
    captions = load_captions(args.captions)
    check = check_captions(captions, args.corpus if Path(args.corpus).exists() else None)
    if check["unknown_categories"] or check["bad_sides"] or check["template_matches"] or check["equal_to_a_corpus_text"] \
            or check["duplicates"]:
        raise MotionGenError(f"{args.captions}: the caption set fails its own check: "
                             + json.dumps({k: v for k, v in check.items() if v and k != "captions"})[:800])
    res = {"captions_file": str(args.captions), "check": check}
    if not args.check_only:
        import torch

        from eval.lm_category_check import _load

        torch.set_num_threads(args.threads)
        gen, _, _, judge = _load(args.lm, args.vqvae, args.corpus, args.cache_dir, "test")
        use_text_bank(gen, args)
        kw = sampling_kwargs(args)
        used = gen.resolve_sampling(**{k: v for k, v in kw.items() if k != "greedy"})
        res = {"model": str(args.lm), "seeds": args.seeds, **res,
               **score(gen, judge, captions, args.seeds, args.seed, args.batch_size, **kw),
               "sampling": {**used, "greedy": bool(args.greedy), "seed": args.seed},
               "judge": "1-NN over VQ-decoded single-category train motions (eval/lm_category_check.py), plus "
                        "eval/side_check.py's side judge where a caption names a side"}
    res["total_s"] = round(time.time() - t0, 1)
    print_json(res, args.out)
    return res


if __name__ == "__main__":
    from motiongen.core.errors import run_script

    run_script(main, "python -m eval.written_captions")
