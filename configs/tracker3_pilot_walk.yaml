# Pilot for issue 25 (tracker third round): can the policy learn to walk when it trains on walking alone? A walking
# specialist warm-started from the main run (iteration 1,550: real walks 0%, scripted walk forward ~21%), trained only on
# the stepping categories of every corpus (scripted walks, turns, side steps, marching; the real walks and walking
# turns; their IK references and mirrored copies) and validated on the same categories. If it learns them, the
# general policy's gap is the share of training walking gets (a walking phase, distillation); if not, it is the
# task itself (observation, gains, samples).
# Result (fifth session, +275): stepping val scripted 63% -> 78%, real walks 0%; real val walks fall at 1.50 s
# (median) against 1.30 s for iteration 1,550 (docs/RESULTS.md).
#   motiongen train-tracker --config configs/tracker3_pilot_walk.yaml
base: tracker3.yaml
output_dir: runs/tracker3_pilot_walk
init_from: state/tracker3
categories: [walk_forward, walk_backward, turn_left, turn_right, side_step_left, side_step_right, march_in_place,
             bvh-walk, bvh-walk-turn-left, bvh-walk-turn-right, bvh-walk-back, bvh-walk-left, bvh-walk-right]
eval_categories: [walk_forward, walk_backward, turn_left, turn_right, side_step_left, side_step_right, march_in_place,
                  bvh-walk, bvh-walk-turn-left, bvh-walk-turn-right, bvh-walk-back, bvh-walk-left, bvh-walk-right]
eval_interval: 50
# a fresh optimiser: start below 1e-3 (the linvel pilot lost 13 points of val on its first update at 1e-3); the
# adaptive schedule (KL 0.05) takes it from there
ppo:
  algorithm: {learning_rate: 2.0e-4}
env:
  threads: 1          # one core: the pilot runs beside the LM's training (one thread)
torch_threads: 1
