# Third round (issue 27): the five-part VQ-VAE on the combined corpus: the scripted clips rebuilt with the curved
# walks (data/corpus3) beside the retargeted Bandai-Namco clips, every train clip also mirrored left-right
# (data/combined3). Architecture and losses are configs/vqvae.yaml's.
#   motiongen data build --out data/corpus3
#   motiongen data combine --scripted data/corpus3 --real data/bandai_g1 --out data/combined3 --mirror-train
#   motiongen train-vqvae --config configs/vqvae3.yaml        (re-run the same command to resume)
base: vqvae.yaml
train:
  corpus: data/combined3
  output_dir: runs/vqvae3
