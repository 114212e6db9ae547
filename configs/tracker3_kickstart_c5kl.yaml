# Issue 25 (tracker third round): configs/tracker3_kickstart_c5.yaml with PPO's trust region 5x tighter (adaptive
# learning rate held to KL 0.01 per update, rsl_rl's default; the tracker's configs use 0.05), from c5's iteration 300
# (state/tracker3_kickstart_c5_300: weights only). The c5 run's held-out val60 moved 39 -> 44 -> 36 of 60 clips at
# iterations 150, 300, 450 (its turns 27, 28, 25 of 46) without a trend: a large step per update can undo what the
# last one gained. This pilot asks whether smaller steps keep the best checkpoint's level and build on it.
# Result (docs/RESULTS.md, eleventh session; 725 iterations, 8.9M samples, 3,177 s): in-training val60 0.71 (c5: 0.67);
# at 300 val60 44/60, walks 14/20, turns 36/46, the best on val; on the real test split 72.9% success, 27% falls,
# walks 17/20, turns 22/46; but scripted test 30.7% non-jump, 0% jump (trained on real clips only). The control
# from 725 (configs/tracker3_kickstart_c5kl725.yaml) stays at c5's 0.66: the
# level is the start's, and the start was chosen on the same val clips.
#   motiongen train-tracker --config configs/tracker3_kickstart_c5kl.yaml --max-minutes 60 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_kickstart_c5.yaml
output_dir: runs/tracker3_kickstart_c5kl
init_from: state/tracker3_kickstart_c5_300
ppo:
  algorithm:
    desired_kl: 0.01
