# Third round (issue 27): configs/vqvae3.yaml's run was still improving when its cosine ended (val MPJPE 29.9 ->
# 26.7 -> 24.1 mm at steps 3,500 / 4,000 / 4,500; test 24.5 mm scripted, 73.1 mm real): a second cosine from its
# weights (state/vqvae3), at half the peak learning rate, as the first round's LM had (configs/lm_base_continue.yaml).
#   motiongen train-vqvae --config configs/vqvae3_continue.yaml
#   python -m tokenizer_vqvae.export runs/vqvae3b/best state/vqvae3     (when it is better on val)
# Done in the third session (val 24.1 -> 18.8 mm): state/vqvae3 now holds the continued model; the first run's
# weights, which this run started from, are state/vqvae3 at git 034c624.
base: vqvae3.yaml
train:
  output_dir: runs/vqvae3b
  init_from: state/vqvae3
  lr: 5.0e-4
  warmup_steps: 100
  max_steps: 3500
