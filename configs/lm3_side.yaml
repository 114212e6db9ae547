# Third round (issue 27), base LM, side pilot: the side check found the base side-blind (eval.side_cause: swapping
# left and right in the text changes log p of the motion by 0.1-0.3 nats). The cause is that nothing in the loss
# asks the text's side word to matter more than a little: the mirrored pairs are separate examples, and averaging
# a left and a right wave (a two-handed wave) costs little NLL. Here the same motion tokens are also scored under
# the side-swapped text and a hinge asks the true text to explain them by 5 nats more (train.side_contrast, up to 8
# rows of each batch). From state/lm3-base (after configs/lm3_continue.yaml), a short cosine; judged on val:
# the side margins (eval.side_cause), the side check, val loss and category match against state/lm3-base.
# Result (fifth session, 352 steps): side margins +1.6 to +10.9 nats (base +0.06 to +1.61), other-side samples in the
# side check 66 -> 23 of 310, val loss 1.836 (base 1.844), val category match 62.0% (61.9%): docs/RESULTS.md.
#   motiongen train-lm --config configs/lm3_side.yaml        (after configs/lm3_continue.yaml; re-run to resume)
base: lm3.yaml
model:
  init_from: state/lm3-base
train:
  output_dir: runs/lm3-side
  export_dir: state/lm3-side
  seed: 3
  lr: 5.0e-4
  warmup_steps: 20
  time_budget_minutes: 30
  side_contrast: 1.0
  side_contrast_margin: 5.0
  side_contrast_max: 8
