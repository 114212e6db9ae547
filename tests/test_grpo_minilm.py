"""The MiniLM-conditioned LM under TRL's GRPOTrainer (grpo_finetune.py, one CPU process, 2 steps): TRL samples it
with `generate(input_ids=..., attention_mask=...)`, scores it with `model(input_ids, attention_mask)`, builds its
reference model with AutoModelForCausalLM, and the gradient reaches the text projections."""
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_grpo_runs_on_the_minilm_lm(tiny_corpus, tmp_path):
    from safetensors.torch import load_file

    from motiongen.apps.generate import MotionGenerator
    from lm_testing import train_tiny

    vq_dir, lm_dir = train_tiny(tmp_path / "models", tiny_corpus, lm_steps=8, text_encoder="minilm")
    out = tmp_path / "run"
    kv = {"model": lm_dir, "vqvae": vq_dir, "corpus": tiny_corpus, "output_dir": out, "max_steps": 2}
    env = dict(os.environ, OMP_NUM_THREADS="1", TOKENIZERS_PARALLELISM="false")
    env.pop("ACCELERATE_USE_CPU", None)
    r = subprocess.run([sys.executable, str(REPO / "grpo_finetune.py"), "--config", str(REPO / "configs/grpo_tiny.yaml"),
                        *[f"{k}={v}" for k, v in kv.items()]], capture_output=True, text=True, cwd=REPO, env=env,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    steps = [row for row in map(json.loads, (out / "log.jsonl").read_text().splitlines()) if "reward" in row]
    assert len(steps) == 2 and all(row["invalid_rate"] == 0.0 for row in steps)
    before, after = load_file(str(lm_dir / "model.safetensors")), load_file(str(out / "final" / "model.safetensors"))
    assert set(before) == set(after)  # still no MiniLM weights in the checkpoint
    assert not (before["transformer.wte.text_proj.weight"] == after["transformer.wte.text_proj.weight"]).all()
    gen = MotionGenerator.from_pretrained(out / "final")
    assert type(gen.model).__name__ == "MotionLMForCausalLM"
    assert gen.generate("wave then squat", max_steps=3).keypoints.shape[1:] == (15, 3)
