# Issue 25 (tracker third round): PPO from the distilled student with the teachers still in the loss (kickstarting,
# Schmitt et al. 2018), and a locomotion share set by the acceptance rather than by clip counts.
# Distillation (configs/tracker3_distill.yaml) can only reach its teachers: each category is labelled by the policy
# that tracked it best (walks: state/tracker3_walks; everything else: state/tracker3_real), and the student regresses
# onto them. PPO on its own had forgotten the walks once its samples moved to what failed then (walks 13/20 -> 1/20).
# Here the reward takes the student past its teachers, and the teacher term
#   kickstart_coef * decay**i * mean ||mu_student - mu_teacher||^2   (held at kickstart_min)
# keeps each category near what its teacher does while the reward improves it.
# The first pilot (configs/tracker3_kickstart_c2.yaml: coefficient 2, x0.999 per iteration, floor 0.5) let PPO pull
# the student away from its teachers: the teacher term rose 0.006 -> 0.033 per action in 400 iterations, the val
# walks went 11/20 -> 6/20, and failure-based sampling put 24% of the samples on the runs (uniform 11%) against 7%
# on the walks. A coefficient of 20 (constant) kept the teacher term at 0.009-0.011 for 200 iterations (in-training
# val 0.60-0.70; that run was lost with its machine). So here: coefficient 20, and the walks and walking turns, the
# acceptance's own target (>= 90%), keep 39% of the samples (uniform: 22%); every other category keeps half its
# share of the clips; the rest (22%) follows the failures.
#   motiongen train-tracker --config configs/tracker3_kickstart.yaml --max-minutes 100 env.threads=1 torch_threads=1
#   (re-run to resume; --resume-from state/tracker3_kickstart on a fresh machine)
base: tracker3_real.yaml
output_dir: runs/tracker3_kickstart
init_from: state/tracker3_distill
max_steps: 6000
env:
  sampling:
    category_floor: 0.5
    category_min_share: {bvh-walk: 0.15, bvh-walk-turn-left: 0.12, bvh-walk-turn-right: 0.12}
ppo:
  algorithm:
    class_name: tracker.distill:KickstartPPO
    kickstart_coef: 20.0
    kickstart_decay: 1.0
    teachers:
      - path: state/tracker3_walks
        categories: [bvh-walk, bvh-walk-turn-left, bvh-walk-turn-right, bvh-run, bvh-walk-back]
      - path: state/tracker3_real
        categories: null
