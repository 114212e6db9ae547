"""GRPO's trainer: TRL's GRPOTrainer with kill-safe, pickle-free checkpoints (`KillSafeGRPOTrainer`), the reward
suite of rewards.trl_adapters, and sampling within the motion grammar (motiongen.lm.grammar) on every generation
path: the LM is loaded as a subclass of its own class whose `generate` adds the grammar's logits processor
(`grammar_constrained`; TRL calls `generate` with a GenerationConfig, which cannot hold a processor), and vLLM
gets the grammar as its structured-outputs regex (`motion_regex`)."""
from __future__ import annotations

import json
import os
import random
import shutil
import sys
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from motiongen.core.errors import MotionGenError
from motiongen.core.io import trim_jsonl
from motiongen.core.skeleton import NUM_PARTS
from motiongen.core.training import load_optimizer, optimizer_to_flat, save_optimizer
from motiongen.data.schema import load_corpus
from motiongen.grpo.checkpoints import (
    EXTRA_STATE,
    OPTIMIZER_ST,
    SCHEDULER_JSON,
    from_json,
    generation_buffer_from_safetensors,
    generation_buffer_to_safetensors,
    legacy_optimizer_state,
    publish_checkpoint,
    staging_dir,
    to_json,
)
from motiongen.grpo.config import parse_config
from motiongen.grpo.prompts import build_prompts
from motiongen.lm.grammar import MotionGrammarLogitsProcessor, motion_regex
from motiongen.lm.vocab import MotionVocab
from rewards.trl_adapters import MotionRewardSuite
from tokenizer_vqvae import MotionVQVAE


@lru_cache(maxsize=None)
def _grammar_class(base: type) -> type:
    """`base` (a transformers causal-LM class) whose `generate` also applies its `motion_grammar`; named like
    `base`, so that a saved config.json names the architecture it always did."""
    from transformers import LogitsProcessorList

    def generate(self, *args, logits_processor=None, **kwargs):
        grammar = getattr(self, "motion_grammar", None)
        if grammar is None:
            return base.generate(self, *args, logits_processor=logits_processor, **kwargs)
        calls = grammar.calls
        out = base.generate(self, *args, logits_processor=LogitsProcessorList([*(logits_processor or []), grammar]),
                            **kwargs)
        if grammar.calls == calls:  # a transformers path that bypassed the processors: never raw sampling
            raise MotionGenError("generate sampled without the motion grammar's logits processor")
        return out

    return type(base.__name__, (base,), {"generate": generate, "__module__": base.__module__,
                                         "__doc__": f"{base.__name__} sampling within the motion grammar"})


def check_sampler(margs, args) -> None:
    """constrained_sampling needs a sampler the grammar reaches: TRL's transformers `generate` (the processor) or
    vLLM (the regex); transformers' continuous batching takes neither."""
    if margs.constrained_sampling and args.use_transformers_continuous_batching:
        raise MotionGenError("constrained_sampling needs TRL's transformers `generate` or vLLM sampling: set "
                             "use_transformers_continuous_batching to false (or constrained_sampling to false)")


def with_vllm_grammar(args, vocab: MotionVocab, max_steps: int):
    """`args` (a GRPOConfig) with the motion grammar as vLLM's structured-outputs regex when vLLM samples (a regex
    the config already gives is kept). Set after GRPOConfig's checks ran (re-running them refuses the batch sizes
    they derived), so their one rule for structured outputs is checked here."""
    if not args.use_vllm or args.vllm_structured_outputs_regex is not None:
        return args
    if not args.top_k:  # GRPOConfig: vLLM bounds the candidate set of structured outputs with top_k
        raise MotionGenError("constrained_sampling with use_vllm needs top_k > 0 (vLLM's structured outputs)")
    args.vllm_structured_outputs_regex = motion_regex(vocab, 1, max_steps)
    return args


def grammar_constrained(config) -> type:
    """The grammar-constrained subclass of the causal-LM class transformers builds for `config`."""
    from transformers import MODEL_FOR_CAUSAL_LM_MAPPING

    return _grammar_class(MODEL_FOR_CAUSAL_LM_MAPPING[type(config)])


def _jsonl_callback(path: Path):
    from transformers import TrainerCallback

    class JsonlLogger(TrainerCallback):
        """Every log event as one JSON line (main process only), appended so resumed runs keep their history.
        At the start of training the rows of steps after the starting step are dropped: a killed run logged them
        after its last checkpoint, and the resumed run trains and logs those steps again."""

        def on_train_begin(self, args, state, control, **kwargs):
            if state.is_world_process_zero:
                step = int(state.global_step)
                trim_jsonl(path, lambda row: isinstance(row, dict) and int(row.get("step", 0)) <= step)

        def on_log(self, args, state, control, logs=None, **kwargs):
            if not state.is_world_process_zero or not logs:
                return
            row = {"step": int(state.global_step), "time": time.time()}
            row.update({k: (float(v) if isinstance(v, (int, float, np.floating)) else v) for k, v in logs.items()})
            with path.open("a") as f:
                f.write(json.dumps(row) + "\n")

    return JsonlLogger()


def _timing_callback(trainer_ref: dict):
    from transformers import TrainerCallback

    class StepTimer(TrainerCallback):
        def on_step_begin(self, args, state, control, **kwargs):
            trainer_ref["t0"] = time.perf_counter()

        def on_step_end(self, args, state, control, **kwargs):
            trainer_ref.setdefault("steps", []).append(time.perf_counter() - trainer_ref.get("t0", time.perf_counter()))

    return StepTimer()


def trainer_class():
    """GRPOTrainer sampling within the motion grammar, with atomic checkpoint folders and pickle-free optimizer /
    scheduler / RNG state."""

    import torch
    from safetensors import safe_open
    from safetensors.torch import save_file
    from transformers import utils as tu
    from transformers.trainer_utils import PREFIX_CHECKPOINT_DIR, rotate_checkpoints
    from transformers.training_args import ParallelMode
    from trl import GRPOTrainer

    def other_devices() -> bool:  # RNG / device states we don't serialise ourselves: leave them to transformers
        return any(f() for f in (tu.is_torch_xla_available, tu.is_torch_npu_available, tu.is_torch_hpu_available,
                                 tu.is_torch_mlu_available, tu.is_torch_musa_available))

    class KillSafeGRPOTrainer(GRPOTrainer):
        """The private Trainer/TRL methods it overrides, and why each is still needed (none has a public hook):
        - `_get_output_dir`, `_save_checkpoint`: transformers writes a checkpoint straight into checkpoint-N, so a
          kill leaves a half folder that the next run would resume from; here it is written aside and renamed.
        - `_save_optimizer_and_scheduler` / `_load_optimizer_and_scheduler`: transformers pickles them
          (torch.save); here they are safetensors + JSON. The load also restores TRL's generation buffer, the
          one call of a resume after the trainer state is loaded.
        - `_save_rng_state` / `_load_rng_state`: pickled by transformers too.
        TRL's private `_buffered_inputs` / `_step` (its generation buffer and position in it) are saved and set
        so that a checkpoint inside a generation block (num_iterations > 1) resumes exactly."""

        extra_state = None  # (get: () -> dict, set: dict -> None) for our own counters, see build_trainer
        _staging: Path | None = None

        # -- checkpoint folder: written aside, renamed into place when whole ------------------------------------
        def _get_output_dir(self, trial):
            return str(self._staging) if self._staging is not None else super()._get_output_dir(trial)

        def _save_checkpoint(self, model, trial):
            run_dir = Path(super()._get_output_dir(trial))
            name = f"{PREFIX_CHECKPOINT_DIR}-{self.state.global_step}"
            staging = staging_dir(run_dir, self.state.global_step)
            if self.args.should_save:
                shutil.rmtree(staging, ignore_errors=True)
                staging.mkdir(parents=True)
            self.accelerator.wait_for_everyone()
            self._staging = staging  # transformers and TRL write into staging/checkpoint-N
            try:
                super()._save_checkpoint(model, trial)
                self._save_generation_buffer(staging / name)
                if self.args.should_save and self.extra_state is not None:
                    (staging / name / EXTRA_STATE).write_text(json.dumps(self.extra_state[0]()) + "\n")
            finally:
                self._staging = None
            self.accelerator.wait_for_everyone()  # every process wrote its RNG state
            if self.args.should_save:
                publish_checkpoint(staging, run_dir / name)
                rotate_checkpoints(output_dir=str(run_dir), save_total_limit=self.args.save_total_limit,
                                   best_model_checkpoint=self.state.best_model_checkpoint, use_mtime=False)
            self.accelerator.wait_for_everyone()

        # -- TRL's generation buffer: with num_iterations > 1 a checkpoint can fall inside a generation block -----
        def _buffer_file(self, folder) -> Path:
            name = "generation_buffer.safetensors" if self.args.world_size <= 1 else \
                f"generation_buffer_{self.args.process_index}.safetensors"
            return Path(folder, name)

        def _mid_block(self) -> bool:
            every = self.args.steps_per_generation * self.num_iterations
            return (self.state.global_step * self.args.gradient_accumulation_steps) % every != 0

        def _save_generation_buffer(self, folder: Path) -> None:
            """Save the completions the next steps will train on, which TRL would otherwise re-generate (with other
            samples) on resume."""
            if self._buffered_inputs is None or not self._mid_block():
                return
            try:
                tensors, meta = generation_buffer_to_safetensors(self._buffered_inputs)
            except TypeError as exc:
                print(f"grpo_finetune: warning: generation buffer not saved ({exc}); resuming from "
                      f"{folder.name} re-generates its completions", file=sys.stderr)
                return
            save_file(tensors, str(self._buffer_file(folder)), metadata=meta)

        def _load_generation_buffer(self, checkpoint) -> None:
            path = self._buffer_file(checkpoint)
            if path.is_file() and self._mid_block():
                self._buffered_inputs = generation_buffer_from_safetensors(path, self.accelerator.device)
                self._step = self.state.global_step * self.args.gradient_accumulation_steps

        # -- optimizer + scheduler: safetensors + JSON ------------------------------------------------------------
        def _plain(self) -> bool:
            return not (self.is_deepspeed_enabled or self.is_fsdp_enabled or tu.is_torch_xla_available()
                        or tu.is_sagemaker_mp_enabled())

        def _save_optimizer_and_scheduler(self, output_dir):
            if not self._plain():
                return super()._save_optimizer_and_scheduler(output_dir)
            if not self.args.should_save:
                return None
            try:
                sched = json.dumps(to_json(self.lr_scheduler.state_dict()))
                tensors, meta = optimizer_to_flat(self.optimizer)
                json.dumps(meta)  # a state JSON cannot hold: transformers' torch.save below
            except TypeError:
                return super()._save_optimizer_and_scheduler(output_dir)
            os.makedirs(output_dir, exist_ok=True)
            save_optimizer(output_dir, self.optimizer)
            Path(output_dir, SCHEDULER_JSON).write_text(sched + "\n")
            return None

        def _load_optimizer_and_scheduler(self, checkpoint):
            super()._load_optimizer_and_scheduler(checkpoint)  # legacy optimizer.pt / scheduler.pt; TRL's own state
            if checkpoint is None:
                return
            self._load_generation_buffer(checkpoint)  # called once per resume, after the trainer state is loaded
            if not self._plain():
                return
            opt, sched = Path(checkpoint, OPTIMIZER_ST), Path(checkpoint, SCHEDULER_JSON)
            if opt.is_file() and sched.is_file():
                if load_optimizer(checkpoint, self.optimizer) is None:  # written before the shared format
                    self.optimizer.load_state_dict(legacy_optimizer_state(opt))
                self.lr_scheduler.load_state_dict(from_json(json.loads(sched.read_text())))

        # -- RNG state: safetensors -------------------------------------------------------------------------------
        def _rng_file(self, folder) -> Path:
            name = "rng_state.safetensors" if self.args.world_size <= 1 else \
                f"rng_state_{self.args.process_index}.safetensors"
            return Path(folder, name)

        def _save_rng_state(self, output_dir):
            if other_devices():
                return super()._save_rng_state(output_dir)
            distributed = self.args.parallel_mode == ParallelMode.DISTRIBUTED
            py, npst = random.getstate(), np.random.get_state()
            tensors = {"python": torch.tensor(py[1], dtype=torch.int64),
                       "numpy": torch.from_numpy(np.asarray(npst[1], dtype=np.int64)),
                       "cpu": torch.random.get_rng_state()}
            meta = {"format": "motiongen.rng/1", "python": json.dumps([py[0], py[2]]),
                    "numpy": json.dumps([npst[0], int(npst[2]), int(npst[3]), float(npst[4])])}
            if torch.cuda.is_available():
                states = torch.cuda.random.get_rng_state_all() if distributed else [torch.cuda.random.get_rng_state()]
                tensors.update({f"cuda.{i}": s for i, s in enumerate(states)})
                meta["cuda"] = "all" if distributed else "current"
            os.makedirs(output_dir, exist_ok=True)
            save_file(tensors, str(self._rng_file(output_dir)), metadata=meta)
            return None

        def _load_rng_state(self, checkpoint):
            if checkpoint is None:
                return None
            path = self._rng_file(checkpoint)
            if not path.is_file():  # legacy rng_state*.pth (transformers loads it with weights_only=True)
                return super()._load_rng_state(checkpoint)
            with safe_open(str(path), framework="pt", device="cpu") as f:
                meta = f.metadata()
                t = {k: f.get_tensor(k) for k in f.keys()}
            version, gauss = json.loads(meta["python"])
            random.setstate((version, tuple(int(x) for x in t["python"].tolist()), gauss))
            kind, pos, has_gauss, cached = json.loads(meta["numpy"])
            np.random.set_state((kind, t["numpy"].numpy().astype(np.uint32), pos, has_gauss, cached))
            torch.random.set_rng_state(t["cpu"])
            if torch.cuda.is_available() and "cuda.0" in t:
                cuda = [t[f"cuda.{i}"] for i in range(sum(k.startswith("cuda.") for k in t))]
                try:
                    if meta.get("cuda") == "all" and self.args.parallel_mode == ParallelMode.DISTRIBUTED:
                        torch.cuda.random.set_rng_state_all(cuda)
                    else:
                        torch.cuda.random.set_rng_state(cuda[0])
                except Exception as exc:  # as transformers: go on, but the continuation is no longer exact
                    print(f"grpo_finetune: warning: CUDA RNG state not restored ({exc})", file=sys.stderr)
            return None

    return KillSafeGRPOTrainer


def build_trainer(cfg: dict, output_dir: Path):
    """The GRPO trainer of a `load_config` dict, writing into `output_dir`; returns (trainer, reward suite,
    tokenizer, step timer)."""
    import torch
    from datasets import Dataset
    from transformers import AutoConfig, AutoModelForCausalLM, AutoTokenizer

    margs, reward_cfg, args = parse_config({**cfg, "output_dir": str(output_dir)})
    check_sampler(margs, args)
    torch.set_num_threads(margs.num_threads)
    model_dir = Path(margs.model)
    if not (model_dir / "config.json").exists():
        raise MotionGenError(f"model folder {model_dir} has no config.json (train one with `motiongen train-lm`)")
    tok = AutoTokenizer.from_pretrained(str(model_dir))
    vocab = MotionVocab.from_tokenizer(tok)
    vq_dir = margs.vqvae
    if not vq_dir:
        meta = json.loads((model_dir / "motiongen.json").read_text()) if (model_dir / "motiongen.json").exists() else {}
        vq_dir = meta.get("vqvae_dir")
        if not vq_dir:
            raise MotionGenError(f"{model_dir}/motiongen.json names no vqvae_dir: set the config key vqvae")
    vq = MotionVQVAE.from_pretrained(vq_dir)
    dd = load_corpus(margs.corpus)
    rng = np.random.default_rng(args.seed)
    rows, gts = build_prompts(margs, vq, dd["train"], rng, seed=args.seed)
    dataset = Dataset.from_list(rows)

    max_steps_motion = args.max_completion_length // NUM_PARTS
    if margs.constrained_sampling:
        # sample within the motion grammar on every path: TRL's transformers sampling calls the model's own
        # `generate`, which adds the grammar's logits processor; vLLM gets the same grammar as a regex
        args = with_vllm_grammar(args, vocab, max_steps_motion)
        model = grammar_constrained(AutoConfig.from_pretrained(str(model_dir))).from_pretrained(
            str(model_dir), dtype=torch.float32)
        model.motion_grammar = MotionGrammarLogitsProcessor(vocab, min_steps=1, max_steps=max_steps_motion)
    else:
        model = AutoModelForCausalLM.from_pretrained(str(model_dir), dtype=torch.float32)
    # TRL stops generation at the model's eos; ours is the end-of-motion marker
    model.generation_config.eos_token_id = vocab.end_id
    model.generation_config.pad_token_id = vocab.pad_id
    suite = MotionRewardSuite(vq, vocab, gts, reward_cfg, max_steps=max_steps_motion)

    peft_config = None
    if margs.lora:
        from peft import LoraConfig

        peft_config = LoraConfig(r=margs.lora_r, lora_alpha=margs.lora_alpha, lora_dropout=margs.lora_dropout,
                                 target_modules=margs.lora_target_modules, task_type="CAUSAL_LM")
    timer: dict = {}
    trainer = trainer_class()(model=model, reward_funcs=suite.reward_funcs(), args=args, train_dataset=dataset,
                               processing_class=tok, peft_config=peft_config,
                               callbacks=[_jsonl_callback(output_dir / "log.jsonl"), _timing_callback(timer)])

    def get_extra() -> dict:
        return {"n_seen": suite.n_seen, "n_invalid": suite.n_invalid, "step_seconds": list(timer.get("steps", []))}

    def set_extra(d: dict) -> None:
        suite.n_seen, suite.n_invalid = int(d["n_seen"]), int(d["n_invalid"])
        timer["steps"] = [float(x) for x in d.get("step_seconds", [])]

    trainer.extra_state = (get_extra, set_extra)
    return trainer, suite, tok, timer
