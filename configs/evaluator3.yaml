# Third round (issue 27): the text-motion evaluator on the combined corpus (configs/vqvae3.yaml's data/combined3),
# which the round's FID, R-Precision and MMDist are measured with. Model and schedule are configs/evaluator.yaml's.
#   motiongen train-evaluator --config configs/evaluator3.yaml
base: evaluator.yaml
train:
  corpus: data/combined3
  output_dir: runs/evaluator3
  # kept beside the run state until the round's models ship (checkpoints/ stays under 80 MB: the round-2 models
  # are still the shipped ones)
  export_dir: state/evaluator3
