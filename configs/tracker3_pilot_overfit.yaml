# Diagnostic for issue 25 (tracker third round): can this environment and PPO learn to track a few real walks at all?
# The main run (state/tracker3, iteration 1,875) falls on about every real walk, val and train alike; every pilot so
# far (walking specialist, ankle servos, slower playback in eval) changed the mix and still fell within ~1.5 s.
# Here the policy trains on 8 real train-split walks only (and their mirrors), from the main run's state, and is
# validated on the same 8 clips (eval_split: train, the same seed picks the same clips). BeyondMimic trains one
# policy per motion; if ours cannot learn 8 walks in a few hundred iterations, the task set-up (gains, action scale,
# terminations, observation) is the blocker, not the number of samples or the data mix.
#   motiongen train-tracker --config configs/tracker3_pilot_overfit.yaml
base: tracker3.yaml
output_dir: runs/tracker3_pilot_overfit
init_from: state/tracker3
corpus: data/bandai_g1
extra_corpora: []
categories: [bvh-walk]
max_clips: 8
eval_corpora: [data/bandai_g1]
eval_split: train
eval_categories: [bvh-walk]
eval_clips: 8
eval_interval: 25
ppo:
  algorithm: {learning_rate: 2.0e-4}
env:
  threads: 1          # one core: the pilot runs beside the LM's training (one thread)
torch_threads: 1
