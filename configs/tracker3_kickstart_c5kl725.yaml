# Issue 25 (tracker third round): the control of configs/tracker3_kickstart_c5kl.yaml: the same tighter trust region
# (KL 0.01), from c5's own start (state/tracker3_kickstart_725) rather than from c5's best checkpoint, so that the
# effect of the trust region is not the effect of the start.
# Result (docs/RESULTS.md, eleventh session; stopped at 325, 4.0M samples, 1,448 s): in-training val60 0.66 (c5: 0.67);
# val60 36 and 39 of 60 at 150 and 300, walks 13 and 14/20, turns 27 and 26/46.
#   motiongen train-tracker --config configs/tracker3_kickstart_c5kl725.yaml --max-minutes 25 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_kickstart_c5kl.yaml
output_dir: runs/tracker3_kickstart_c5kl725
init_from: state/tracker3_kickstart_725
