# Issue 25 (tracker third round): configs/tracker3_kickstart.yaml with a 4x looser teacher term, from that run's
# iteration 725 (state/tracker3_kickstart_725: weights only). At coefficient 20 the walks held near their teacher's
# level (15/20 of the val walks at 725, the teacher 13/20) while the turns rose 18/46 -> 27/46: the teacher term keeps
# the student near a walks teacher that itself holds 13/20. With the locomotion share kept (walks and turns 39% of the
# samples), the hypothesis was that coefficient 5 lets the reward move the walks further than 20; the c2 pilot, which lost
# the walks, had neither the share nor this start.
# Result (docs/RESULTS.md, eleventh session): flat. val60 39/44/36/40/40 of 60 at 150/300/450/600/900, walks
# 12-14/20, turns 25-29/46; in-training val60 0.66-0.67 over 1,000 iterations (12.3M samples, 4,289 s).
#   motiongen train-tracker --config configs/tracker3_kickstart_c5.yaml --max-minutes 45 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_kickstart.yaml
output_dir: runs/tracker3_kickstart_c5
init_from: state/tracker3_kickstart_725
ppo:
  algorithm:
    kickstart_coef: 5.0
