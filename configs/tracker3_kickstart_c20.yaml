# Issue 25 (tracker third round): the ablation of configs/tracker3_kickstart.yaml without its locomotion share:
# kickstarting at coefficient 20 (constant) from state/tracker3_distill, with the sampling of configs/tracker3_real.yaml
# (every category keeps 0.8 x its share of the clips; walks and walking turns 22% of the samples at uniform). Run beside
# it on the other core, so that the two differ only in the share of the samples the walks and turns get.
# Result (docs/RESULTS.md, eleventh session; stopped at 500 iterations, 6.16M samples, 2,421 s): val walks 13/20,
# turns 20/46, 40/60 val clips (eval/results/tracker3_kickstart_c20_*), against 15/20, 27/46, 41/60 at 725 with the
# share (state/tracker3_kickstart_725, eval/results/tracker3_kickstart_725_*).
#   motiongen train-tracker --config configs/tracker3_kickstart_c20.yaml --max-minutes 100 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_kickstart.yaml
output_dir: runs/tracker3_kickstart_c20
env:
  sampling:
    category_floor: 0.8
    category_min_share: null
