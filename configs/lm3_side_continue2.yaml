# Third round (issue 27), base LM with the side contrast, third stage: configs/lm3_side_continue.yaml's 1,445 steps
# (60 min in fp32: train.bf16 auto is off on an AVX2-only CPU, where emulated bfloat16 made a step 8x slower) took
# val loss 1.836 -> 1.705 (still falling), val category match 62.0 -> 71.6%, and the side check's other-side samples
# 23 -> 5 of 310. The same objective, 35 more minutes at a lower peak rate, from state/lm3-side; exported over it.
#   motiongen train-lm --config configs/lm3_side_continue2.yaml        (after configs/lm3_side_continue.yaml)
base: lm3_side_continue.yaml
train:
  output_dir: runs/lm3-side-continue2
  seed: 5
  lr: 3.0e-4
  time_budget_minutes: 35
