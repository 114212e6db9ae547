"""`motiongen train-evaluator --config configs/evaluator.yaml`: train the text-motion retrieval evaluator.

Contrastive (symmetric InfoNCE) training on the corpus's train split only; the val split picks the best
epoch (mean top-1 R-Precision over seeded text pairings, batches of 32, as the tables measure it) and stops
early; the test split is used once at the end for the Real row (R-Precision, FID(test vs train), MMDist,
Diversity over `final_repeats` repetitions), written into MANIFEST.json.

MiniLM sentence embeddings of all corpus texts are computed once and cached in the run folder `output_dir`
(`minilm_cache.safetensors`); the last epoch's weights, optimizer, bookkeeping and RNG states are kept there
too (`last/`), so an interrupted (even killed) run resumes exactly where it stopped and ends with the same weights
as an uninterrupted one (`--fresh` ignores them; the resume rule of motiongen.core.training). The evaluator (the best
val epoch) is written to `<output_dir>/best` and, when set, to `export_dir` (configs/evaluator.yaml:
checkpoints/evaluator). Config: `EvaluatorRunConfig` (model/train sections) from the YAML file plus
`section.key=value` overrides; the old layout (output_dir = the checkpoint, work_dir = the run folder) is still read
for one release.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from eval.data import load_split
from eval.evaluator import (
    Evaluator,
    EvaluatorConfig,
    TextMotionModel,
    model_state,
    pad_features,
    sentence_embedder,
)
from eval.metrics import matching_stats, mean_ci
from eval.t2m_table import real_reference
from motiongen.core.io import atomic_path, git_commit, load_rng_state, save_rng_state, write_atomic_dir
from motiongen.core.training import (
    RunFolder, SupervisedConfig, TrainerCLI, deprecation_note, load_optimizer, lr_at, optimizer_step, option, save_optimizer,
    with_defaults,
)
from motiongen.data.schema import load_corpus

REPO_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class EvaluatorTrainConfig(with_defaults(
        SupervisedConfig,
        output_dir=("runs/evaluator", "run folder: MiniLM cache, last/ (resume state), best/ (the evaluator)"),
        seed=(0, "torch and data-order seed"),
        save_every=(1, "epochs between last/ checkpoints (an epoch is the unit a run resumes from)"),
        weight_decay=(1.0e-4, "AdamW weight decay (matrices only)"),
        max_minutes=(10.0, "wall-clock budget for the epochs; stops after the epoch that would overrun"))):
    max_steps: int | None = option(None, "stop after the epoch in which this many optimizer steps are reached "
                                         "(null: max_epochs, patience and max_minutes decide)")
    export_dir: str | None = option(None, "where the evaluator is also written at the end (e.g. "
                                          "checkpoints/evaluator)")
    batch_size: int = option(128, "clips per contrastive batch")
    max_epochs: int = option(40, "epochs (the cosine ends after the last)")
    patience: int = option(8, "epochs without a val top-1 gain before stopping")
    val_repeats: int = option(5, "text pairings averaged for the per-epoch val score")
    final_repeats: int = option(20, "repetitions for the final val and Real-row (test) metrics")
    max_clips: int | None = option(None, "cap per split (smoke runs)")


@dataclass
class EvaluatorRunConfig:
    model: EvaluatorConfig = option(EvaluatorConfig, "the evaluator (eval.evaluator.EvaluatorConfig)")
    train: EvaluatorTrainConfig = option(EvaluatorTrainConfig, "training")

    @classmethod
    def upgrade(cls, layers):
        """The layout before the shared run config: train.output_dir was the checkpoint and train.work_dir the run
        folder. Where any layer sets work_dir, every layer's output_dir becomes export_dir and work_dir
        output_dir."""
        old = any(isinstance(layer, dict) and "work_dir" in (layer.get("train") or {}) for layer, _ in layers)
        if not old:
            return layers
        deprecation_note("train-evaluator config: train.work_dir is now train.output_dir (the run folder) and the "
                         "old train.output_dir (the checkpoint) train.export_dir")
        for layer, _ in layers:
            t = layer.get("train") if isinstance(layer, dict) else None
            if isinstance(t, dict):
                if "output_dir" in t:
                    t["export_dir"] = t.pop("output_dir")
                if "work_dir" in t:
                    t["output_dir"] = t.pop("work_dir")
        return layers


def _run(cfg, command, progress, args):
    manifest = train(cfg, command=command, progress=progress)
    real = manifest["metrics"]["real_test"]
    t = cfg["train"]
    summary = {"output_dir": t["export_dir"] or str(Path(t["output_dir"]) / "best"), "best_epoch": manifest["best_epoch"],
               "stop_reason": manifest["stop_reason"], "timing_s": manifest["timing_s"],
               "val_top1": round(manifest["metrics"]["val"]["top1"], 4),
               "real_test": {k: (round(v, 4) if isinstance(v, float) else v) for k, v in real.items()}}
    print(json.dumps(summary, indent=2))


CLI = TrainerCLI("train-evaluator", EvaluatorRunConfig, ("export_dir", "corpus", "max_minutes"),
                 "train.lr=5e-4 model.dropout=0.2", _run, config_default="configs/evaluator.yaml",
                 resume="Re-running the same command resumes from <output_dir>/last (a different model config "
                        "there is an error); --fresh starts over.")
add_arguments, run, load_config = CLI.add_arguments, CLI.run, CLI.load_config  # the motiongen CLI's entry points


def _resolve(p) -> Path:
    p = Path(p)
    return p if p.is_absolute() else REPO_ROOT / p


# --------------------------------------------------------------------------------------------------
# Data (load_split lives in eval.data)


def cached_sentence_embeddings(texts: list[str], cache_file: Path, progress: bool = True) -> dict[str, np.ndarray]:
    """MiniLM embeddings for `texts`, read from / added to one safetensors cache file (atomic rewrite)."""
    from safetensors import SafetensorError, safe_open
    from safetensors.numpy import load_file, save_file

    table: dict[str, np.ndarray] = {}
    if cache_file.is_file():
        try:
            with safe_open(str(cache_file), framework="numpy") as f:
                cached_texts = json.loads(f.metadata()["texts"])
            emb = load_file(str(cache_file))["embeddings"]
            if len(cached_texts) == len(emb):
                table = dict(zip(cached_texts, emb))
        except (SafetensorError, OSError, KeyError, TypeError, ValueError):  # a corrupt or foreign cache is recomputed
            table = {}
    missing = sorted(set(texts) - set(table))
    if missing:
        emb = sentence_embedder().encode(missing, progress=progress)
        table.update(zip(missing, emb))
        keys = sorted(table)
        with atomic_path(cache_file) as tmp:
            save_file({"embeddings": np.stack([table[k] for k in keys]).astype(np.float32)}, str(tmp),
                      metadata={"texts": json.dumps(keys)})
    sentence_embedder().add_to_cache(list(table), list(table.values()))
    return table


# --------------------------------------------------------------------------------------------------
# Validation


def retrieval_scores(evaluator: Evaluator, data: dict, text_table: dict, repeats: int, seed: int,
                     motion_emb: np.ndarray | None = None, batch_size: int = 32) -> dict:
    """R-Precision top1..3 and MMDist of real motions against their own texts: each repetition pairs
    every clip with one of its texts (seeded), shuffles and scores consecutive batches of `batch_size`."""

    if motion_emb is None:
        motion_emb = evaluator.embed_features(data["features"])
    rng = np.random.default_rng(seed)
    rp, mmd = [], []
    for _ in range(repeats):
        chosen = [ts[rng.integers(len(ts))] for ts in data["texts"]]
        order = rng.permutation(len(chosen))
        te = evaluator.embed_sentence_embeddings(np.stack([text_table[chosen[i]] for i in order]))
        r, d = matching_stats(te, motion_emb[order], batch_size=batch_size)
        rp.append(r)
        mmd.append(d)
    m, c = mean_ci(np.array(rp))
    d, dc = mean_ci(np.array(mmd))
    return {"top1": float(m[0]), "top2": float(m[1]), "top3": float(m[2]), "top1_ci": float(c[0]),
            "top2_ci": float(c[1]), "top3_ci": float(c[2]), "mm_dist": d, "mm_dist_ci": dc, "repeats": repeats,
            "batch_size": batch_size}


# --------------------------------------------------------------------------------------------------
# Training


def _save_resume(work_dir: Path, model, optimizer, state: dict, best_state: dict, rng):
    from safetensors.torch import save_file

    def write(tmp: Path):
        save_file(model_state(model), str(tmp / "model.safetensors"))
        save_file({k: v.contiguous() for k, v in best_state.items()}, str(tmp / "best.safetensors"))
        save_optimizer(tmp, optimizer)
        (tmp / "state.json").write_text(json.dumps(state, indent=2, default=str))
        save_rng_state(tmp, {"data": rng})  # the next epoch's order and text picks, and torch's (dropout)

    write_atomic_dir(work_dir / "last", write)


def _load_resume(run_folder: RunFolder, model, optimizer, cfg: dict, rng):
    from safetensors.torch import load_file

    state = run_folder.resume_state(cfg["model"], EvaluatorConfig, state_file="state.json")
    if state is None:
        return None
    folder = run_folder.last
    model.load_state_dict(load_file(str(folder / "model.safetensors")))
    # (a state from before optimizer.json kept the optimizer's param groups and scalars in state.json)
    old = None if (folder / "optimizer.json").is_file() else {"param_groups": state.get("param_groups"),
                                                               "scalars": state.get("opt_scalars")}
    load_optimizer(folder, optimizer, meta=old)
    state["best_state"] = load_file(str(folder / "best.safetensors"))
    state["rng_restored"] = load_rng_state(folder, {"data": rng})
    return state


def train(cfg: dict, command: str = "", progress: bool = True, fresh: bool = False) -> dict:
    """Train per `cfg` (from load_config); writes the best model to <train.output_dir>/best (and train.export_dir)
    and returns its MANIFEST (with the val and Real-row test metrics). `fresh`: as train.resume false."""
    t = cfg["train"]
    torch.set_num_threads(int(t["num_threads"]))
    torch.manual_seed(int(t["seed"]))
    rng = np.random.default_rng(int(t["seed"]))
    work_dir = _resolve(t["output_dir"])
    export_dir = _resolve(t["export_dir"]) if t["export_dir"] else None
    folder = RunFolder(work_dir, t["resume"] and not fresh,
                       also_recover=(export_dir, work_dir / "minilm_cache.safetensors"))
    t0 = time.time()

    corpus = load_corpus(t["corpus"])
    data = {s: load_split(corpus[s], t["max_clips"], progress, s) for s in ("train", "val", "test")}
    all_texts = sorted({x for s in data.values() for ts in s["texts"] for x in ts})
    text_table = cached_sentence_embeddings(all_texts, work_dir / "minilm_cache.safetensors", progress)
    prep_s = time.time() - t0

    mcfg = EvaluatorConfig.from_dict(cfg["model"])
    model = TextMotionModel(mcfg)
    # Feature normalisation from train frames only; a floor keeps near-constant features from exploding.
    allf = np.concatenate(data["train"]["features"])
    model.motion.feat_mean.copy_(torch.from_numpy(allf.mean(0)))
    model.motion.feat_std.copy_(torch.from_numpy(np.maximum(allf.std(0), 1e-2)))
    del allf
    decay = [p for n, p in model.named_parameters() if p.ndim >= 2]
    no_decay = [p for n, p in model.named_parameters() if p.ndim < 2]
    optimizer = torch.optim.AdamW([{"params": decay, "weight_decay": t["weight_decay"]},
                                   {"params": no_decay, "weight_decay": 0.0}], lr=t["lr"])

    train_d = data["train"]
    n = len(train_d["features"])
    bs = min(int(t["batch_size"]), n)
    steps_per_epoch = max(1, n // bs)
    total_steps = steps_per_epoch * int(t["max_epochs"])
    ev = Evaluator(model)
    # R-Precision batches of 32 as the field; a split smaller than that (tiny test corpora) uses one batch
    # of all its clips, recorded in the metrics as batch_size.
    rp_bs = {s: min(32, len(data[s]["features"])) for s in ("val", "test")}

    start_epoch, step, best, best_epoch, bad_epochs, history = 0, 0, -1.0, -1, 0, []
    best_state = model_state(model)
    resumed = _load_resume(folder, model, optimizer, cfg, rng)
    stop_reason = "max_epochs"
    if resumed is not None:
        start_epoch, step = resumed["epoch"], resumed["step"]
        best, best_epoch, bad_epochs = resumed["best"], resumed["best_epoch"], resumed["bad_epochs"]
        history, best_state = resumed["history"], resumed["best_state"]
        if not resumed["rng_restored"]:  # a resume state from before RNG states were kept
            rng = np.random.default_rng([int(t["seed"]), start_epoch])
            torch.manual_seed(int(t["seed"]) + start_epoch)
        if bad_epochs >= int(t["patience"]):  # the saved epoch had already stopped the run early
            stop_reason, start_epoch = f"early stop (no val gain for {t['patience']} epochs)", int(t["max_epochs"])
        elif t["max_steps"] is not None and step >= int(t["max_steps"]):  # ... or reached max_steps
            stop_reason, start_epoch = f"max_steps ({t['max_steps']} optimizer steps)", int(t["max_epochs"])
        print(f"train-evaluator: resuming after epoch {resumed['epoch']} (best val top1 {best:.3f})", file=sys.stderr)

    budget_s = float(t["max_minutes"]) * 60.0
    t_train = time.time()
    for epoch in range(start_epoch, int(t["max_epochs"])):
        model.train()
        perm = rng.permutation(n)
        losses = []
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}", disable=not progress, leave=False)
        for b in bar:
            idx = perm[b * bs : (b + 1) * bs]
            chosen = [train_d["texts"][i][rng.integers(len(train_d["texts"][i]))] for i in idx]
            e = torch.from_numpy(np.stack([text_table[c] for c in chosen]))
            x, lengths = pad_features([train_d["features"][i] for i in idx])
            same = torch.tensor([[a == c for c in chosen] for a in chosen])
            lr = lr_at(step, lr=t["lr"], warmup_steps=t["warmup_steps"], total_steps=total_steps,
                       min_lr_ratio=t["min_lr_ratio"])
            loss = model.contrastive_loss(model.encode_text(e), model.encode_motion(x, lengths), same)
            optimizer_step(optimizer, loss, lr, model, t["grad_clip"])
            step += 1
            losses.append(loss.item())
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
        model.eval()
        val = retrieval_scores(ev, data["val"], text_table, int(t["val_repeats"]), seed=int(t["seed"]) + 1,
                               batch_size=rp_bs["val"])
        rec = {"epoch": epoch + 1, "step": step, "loss": float(np.mean(losses)), "val_top1": val["top1"],
               "val_top3": val["top3"], "temperature": float(1.0 / model.logit_scale.detach().exp()),
               "elapsed_s": round(time.time() - t0, 1)}
        history.append(rec)
        if val["top1"] > best:
            best, best_epoch, bad_epochs = val["top1"], epoch + 1, 0
            best_state = model_state(model)
        else:
            bad_epochs += 1
        print(f"train-evaluator: epoch {epoch + 1} loss {rec['loss']:.3f} val top1 {val['top1']:.3f} "
              f"top3 {val['top3']:.3f} (best {best:.3f} @ {best_epoch}) {rec['elapsed_s']:.0f}s", file=sys.stderr)
        reached_steps = t["max_steps"] is not None and step >= int(t["max_steps"])
        if (epoch + 1) % max(1, int(t["save_every"])) == 0 or bad_epochs >= int(t["patience"]) or reached_steps \
                or epoch + 1 == int(t["max_epochs"]):
            _save_resume(work_dir, model, optimizer,
                         {"epoch": epoch + 1, "step": step, "best": best, "best_epoch": best_epoch,
                          "bad_epochs": bad_epochs, "history": history, "config": cfg}, best_state, rng)
        if bad_epochs >= int(t["patience"]):
            stop_reason = f"early stop (no val gain for {t['patience']} epochs)"
            break
        if reached_steps:
            stop_reason = f"max_steps ({t['max_steps']} optimizer steps)"
            break
        epoch_s = (time.time() - t_train) / max(1, epoch + 1 - start_epoch)
        if time.time() - t_train + epoch_s > budget_s:
            stop_reason = f"time budget ({t['max_minutes']} min)"
            break
    train_s = time.time() - t_train

    model.load_state_dict(best_state)
    model.eval()
    ev = Evaluator(model)

    val = retrieval_scores(ev, data["val"], text_table, int(t["final_repeats"]), seed=int(t["seed"]) + 1,
                           batch_size=rp_bs["val"])
    real = real_reference(ev, data["test"], data["train"], repeats=int(t["final_repeats"]), seed=int(t["seed"]),
                          text_table=text_table, batch_size=rp_bs["test"])
    manifest = {
        "command": command,
        "config": cfg,
        "seed": int(t["seed"]),
        "git_commit": git_commit(),
        "corpus": str(t["corpus"]),
        "splits": {s: len(d["features"]) for s, d in data.items()},
        "trained_on": "train split only (val: model selection, test: the metrics below)",
        "best_epoch": best_epoch,
        "stop_reason": stop_reason,
        "history": history,
        "timing_s": {"prepare": round(prep_s, 1), "train": round(train_s, 1), "total": round(time.time() - t0, 1)},
        "torch_threads": int(t["num_threads"]),
        "metrics": {"val": val, "real_test": real},
    }
    for d in (folder.best, export_dir):
        if d is not None:
            ev.save_pretrained(d, manifest)
    return manifest
