# Third round (issue 27), base LM, second cosine: configs/lm3.yaml's 72 minutes gave 1,072 steps on this machine
# (2.3 epochs of the combined corpus; configs/lm2.yaml's base had 2,400 steps over 15 epochs of data/corpus2) and
# val loss was still falling when its schedule ran out (2.70 -> 2.47 -> 2.31 -> 2.24 -> 2.205 at steps 450 / 600 /
# 750 / 900 / 1,050, 2.204 at 1,072). The same
# model and data from state/lm3-base, a fresh schedule from a lower peak; exported over state/lm3-base at the end
# (best val step; its MANIFEST records both stages).
# Result (fifth session): 1,298 steps, val loss 2.204 -> 1.844, val category match 43.6% -> 61.9% (docs/RESULTS.md).
#   motiongen train-lm --config configs/lm3_continue.yaml        (after configs/lm3.yaml; re-run to resume)
base: lm3.yaml
model:
  init_from: state/lm3-base
train:
  output_dir: runs/lm3-base-continue
  export_dir: state/lm3-base
  seed: 2
  lr: 1.0e-3
  warmup_steps: 30
  time_budget_minutes: 90
