# Issue 25 (tracker third round): configs/tracker3_kickstart_c5.yaml with a 2.5x looser teacher term still
# (coefficient 2), from the same start (state/tracker3_kickstart_725) and with the same locomotion share (walks and
# turns 39% of the samples). The first c2 pilot (configs/tracker3_kickstart_c2.yaml, from the distilled student,
# without the share) lost the walks (11/20 -> 6/20) while its samples went to the runs; this one asks whether, with
# the share held, a looser teacher lets the reward take the walks past their teacher (13/20 of the val walks).
# Result (docs/RESULTS.md, eleventh session; stopped at 419): no. val60 39 -> 35 of 60 at 150 -> 300, walks 14 -> 13/20,
# turns 23 -> 22/46; the teacher term rose 0.0065 -> 0.032 per action.
#   motiongen train-tracker --config configs/tracker3_kickstart_c2s.yaml --max-minutes 95 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_kickstart.yaml
output_dir: runs/tracker3_kickstart_c2s
init_from: state/tracker3_kickstart_725
ppo:
  algorithm:
    kickstart_coef: 2.0
