"""GRPO end to end on a tiny VQ-VAE + LM trained here: one CPU process and `accelerate launch` with 2 processes."""
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tiny_models(tiny_corpus, tmp_path_factory):
    from lm_testing import train_tiny

    root = tmp_path_factory.mktemp("grpo_models")
    vq_dir, lm_dir = train_tiny(root, tiny_corpus, lm_steps=20)
    return vq_dir, lm_dir


def _overrides(tiny_corpus, vq_dir, lm_dir, out, **extra):
    kv = {"model": lm_dir, "vqvae": vq_dir, "corpus": tiny_corpus, "output_dir": out, **extra}
    return [f"{k}={v}" for k, v in kv.items()]


def _env():
    env = dict(os.environ, OMP_NUM_THREADS="1", TOKENIZERS_PARALLELISM="false")
    env.pop("ACCELERATE_USE_CPU", None)
    return env


def test_grpo_one_process_then_resume_and_select(tiny_corpus, tiny_models, tmp_path):
    vq_dir, lm_dir = tiny_models
    out = tmp_path / "run"
    cmd = [sys.executable, str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
           *_overrides(tiny_corpus, vq_dir, lm_dir, out), "--select-before-surge"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=_env(), timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    steps = [row for row in rows if "reward" in row]
    assert len(steps) == 2
    for key in ("kl", "completions/mean_length", "rewards/smooth/mean", "rewards/skeleton/mean",
                "rewards/consistency/mean", "rewards/sft/mean", "invalid_rate"):
        assert key in steps[-1], key
    assert steps[-1]["invalid_rate"] == 0.0  # grammar-constrained sampling
    assert (out / "checkpoint-2").is_dir() and (out / "final" / "model.safetensors").exists()
    assert (out / "best" / "MANIFEST.json").exists() and (out / "curves.png").exists()
    # re-running with more steps resumes from checkpoint-2 instead of starting over
    r = subprocess.run(cmd[:-1] + ["max_steps=3"], capture_output=True, text=True, cwd=REPO, env=_env(), timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [row["step"] for row in rows if "reward" in row] == [1, 2, 3]
    _check_final_model(out, Path(lm_dir), last_checkpoint=out / "checkpoint-3")


def _check_final_model(out: Path, lm_dir: Path, last_checkpoint: Path):
    """final/ loads as a plain transformers causal LM holding the weights trained to the last step (those of its
    checkpoint, not the SFT model's), stops at the end-of-motion marker, and samples grammar-valid motion."""
    import torch
    from safetensors.torch import load_file
    from transformers import AutoModelForCausalLM, AutoTokenizer, LogitsProcessorList

    from motiongen.lm.grammar import MotionGrammarLogitsProcessor
    from motiongen.lm.prompt import parse_completion
    from motiongen.lm.vocab import MotionVocab

    final = load_file(str(out / "final" / "model.safetensors"))
    model = AutoModelForCausalLM.from_pretrained(str(out / "final"))
    loaded, trained = model.state_dict(), load_file(str(last_checkpoint / "model.safetensors"))
    assert final.keys() == trained.keys() and all(torch.equal(final[k], trained[k]) for k in final)
    assert all(torch.equal(loaded[k], v) for k, v in final.items())
    initial = load_file(str(lm_dir / "model.safetensors"))
    assert initial.keys() == final.keys() and any(not torch.equal(initial[k], final[k]) for k in final)
    tok = AutoTokenizer.from_pretrained(str(out / "final"))
    vocab = MotionVocab.from_tokenizer(tok)
    assert model.generation_config.eos_token_id == vocab.end_id
    enc = tok(["walk forward <|pose|> <to_1> <ll_2> <rl_3> <la_4> <ra_5> <|motion|>"] * 4, return_tensors="pt")
    torch.manual_seed(0)
    ids = model.generate(**enc, do_sample=True, max_new_tokens=41,
                         logits_processor=LogitsProcessorList([MotionGrammarLogitsProcessor(vocab, 1, 8)]))
    for row in ids[:, enc.input_ids.shape[1]:].tolist():
        codes, status = parse_completion(row, vocab, max_steps=8)
        assert codes is not None and len(codes) >= 1 and status in ("ok", "repaired:no_end"), status


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_grpo_accelerate_two_processes(tiny_corpus, tiny_models, tmp_path):
    """Two really distributed CPU processes (gloo): accelerate's --cpu flag would start only one, so the launch is
    accelerate's torchrun path (--multi_gpu) and the config's use_cpu: true keeps it on the CPU."""
    from safetensors.torch import load_file

    vq_dir, lm_dir = tiny_models
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu", "--num_processes", "2",
           "--num_machines", "1", "--mixed_precision", "no", "--dynamo_backend", "no",
           "--main_process_port", str(_free_port()),
           str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
           *_overrides(tiny_corpus, vq_dir, lm_dir, out, max_steps=2)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=_env(), timeout=900)
    # every rank leaves the gloo group together before exit (motiongen.grpo.run._leave_process_group): a C++
    # abort at teardown ("terminate called without an active exception") is a failure like any other
    assert r.returncode == 0 and "terminate called" not in r.stderr, r.stderr[-3000:]
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    steps = [row for row in rows if "reward" in row]
    assert len(steps) == 2 and all(row["invalid_rate"] == 0.0 for row in steps)
    assert json.loads((out / "final" / "MANIFEST.json").read_text())["world_size"] == 2
    # each rank saved its own RNG state, and the two differ (TRL seeds every process differently)
    ranks = [load_file(str(out / "checkpoint-2" / f"rng_state_{i}.safetensors"))["cpu"] for i in (0, 1)]
    assert not (out / "checkpoint-2" / "rng_state.safetensors").exists() and not ranks[0].equal(ranks[1])


def test_config_is_trls_grpoconfig_plus_ours(tmp_path):
    """One YAML: TRL's GRPOConfig fields go to TRL as given (a string such as 1e-4 typed as its field), our keys to
    MotionArgs / GRPORewardConfig with their defaults, reward_weights from the w_* keys."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from motiongen.grpo import config as g, trainer as gt
    from motiongen.core.errors import MotionGenError

    cfg = g.load_config(str(REPO / "configs/grpo.yaml"), [
        f"output_dir={tmp_path}", "learning_rate=1e-4", "lora_target_modules=[c_attn]", "w_sft=0.5", "top_p=0.9"])
    assert cfg["learning_rate"] == 1e-4 and cfg["lora_dropout"] == 0.0  # typed; our default filled in
    margs, rewards_cfg, args = g.parse_config(cfg)
    assert margs.lora_target_modules == ["c_attn"] and margs.model == "checkpoints/lm-pose-sft"
    assert (args.learning_rate, args.top_p, args.top_k, args.num_generations) == (1e-4, 0.9, 10, 8)
    assert args.reward_weights == [1.0, 1.0, 1.0, 0.5] and rewards_cfg.w_sft == 0.5
    assert args.multi_objective_aggregation == "normalize_then_sum" and args.logging_steps == 1
    with pytest.raises(MotionGenError, match="did you mean 'learning_rate'"):
        g.load_config(str(REPO / "configs/grpo.yaml"), ["learnin_rate=1"])
    with pytest.raises(MotionGenError, match="reward_weights"):
        g.load_config(str(REPO / "configs/grpo.yaml"), ["reward_weights=[1, 1, 1, 1]"])
    # the motion grammar reaches vLLM as its structured-outputs regex; a sampler it cannot reach is refused
    import re

    from motiongen.lm.vocab import MotionVocab
    from transformers import AutoTokenizer

    vocab = MotionVocab.from_tokenizer(AutoTokenizer.from_pretrained(str(REPO / "checkpoints/lm-r0")))
    margs, _, vllm = g.parse_config(g.load_config(str(REPO / "configs/grpo.yaml"), ["use_vllm=true"]))
    regex = gt.with_vllm_grammar(vllm, vocab, 3).vllm_structured_outputs_regex
    step = "".join(f"<{p}_{c}>" for p, c in zip(("to", "ll", "rl", "la", "ra"), (0, 5, vocab.code_num - 1, 2, 3)))
    assert re.fullmatch(regex, step * 2 + "<|endmotion|>") and not re.fullmatch(regex, step * 4 + "<|endmotion|>")
    assert not re.fullmatch(regex, step[:-6] + "<|endmotion|>")  # a step cut short
    assert gt.with_vllm_grammar(args, vocab, 3) is args  # TRL's own generate: the model's logits processor
    margs, _, batching = g.parse_config(g.load_config(str(REPO / "configs/grpo.yaml"),
                                                      ["use_transformers_continuous_batching=true"]))
    with pytest.raises(MotionGenError, match="use_transformers_continuous_batching"):
        gt.check_sampler(margs, batching)


def test_bad_config_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
                        "nonsense_key=1"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "unknown config key" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([sys.executable, str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
                        f"model={tmp_path}", f"output_dir={tmp_path / 'o'}"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2 and "config.json" in r.stderr
