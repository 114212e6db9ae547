# Third round (issue 27), paraphrases: the base with the side contrast (state/lm3-side, configs/lm3_side_continue2.yaml)
# followed held-out paraphrases on 21% of corpus3's test clips, while readers of the same frozen MiniLM features
# (nearest neighbour, centroid, linear probe over the training texts) reach 53-58%. Sentence-only (pieces blanked)
# gives the LM 21%, so it is not the unseen words' pieces alone: the training texts sit in tight clusters (the nearest
# other training text at cosine 0.98 median) and a paraphrase 0.33-0.81 from its nearest, where the model was never
# asked to act. Two augmentations, on top of the same objective: Gaussian noise on the sentence embedding (norm
# ~U(0, 1.5) before re-normalising: cosine down to ~0.55) and 15% of the text pieces blanked (MiniLM still reads them,
# their own positions embed as zero: what `blank_unseen` does at inference for words the LM never saw). From
# state/lm3-side; judged on val (loss, category match, side check) and then on the held-out paraphrases against it.
#   motiongen train-lm --config configs/lm3_para.yaml        (after configs/lm3_side_continue2.yaml; re-run to resume)
base: lm3_side_continue2.yaml
train:
  output_dir: runs/lm3-para
  export_dir: state/lm3-para
  seed: 7
  lr: 3.0e-4
  piece_drop: 0.15
  sentence_noise: 1.5
  time_budget_minutes: 35
