# Issue 25 (tracker third round): configs/tracker3_kickstart.yaml with a 4x looser teacher term, from that run's
# iteration 725 (state/tracker3_kickstart_725: weights only). At coefficient 20 the walks held at their teacher's level
# (13-14/20 of the val walks from iteration 150 to 725) while the turns rose 18/46 -> 27-28/46: the teacher term keeps
# the student near a walks teacher that itself holds 13/20. With the locomotion share kept (walks and turns 39% of the
# samples), coefficient 5 lets the reward move the walks further than coefficient 20 does; the c2 pilot, which lost
# the walks, had neither the share nor this start.
#   motiongen train-tracker --config configs/tracker3_kickstart_c5.yaml --max-minutes 45 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_kickstart.yaml
output_dir: runs/tracker3_kickstart_c5
init_from: state/tracker3_kickstart_725
ppo:
  algorithm:
    kickstart_coef: 5.0
