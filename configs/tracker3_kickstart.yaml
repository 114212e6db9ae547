# Issue 25 (tracker third round): PPO from the distilled student with the teachers still in the loss (kickstarting,
# Schmitt et al. 2018). Distillation (configs/tracker3_distill.yaml) can only reach its teachers: each category is
# labelled by the policy that tracked it best (walks: state/tracker3_walks; everything else: state/tracker3_real),
# and the student regresses onto them. PPO on its own had forgotten the walks once its samples moved to what failed
# then (walks 13/20 -> 1/20). Here the reward takes the student past its teachers, and the teacher term
#   kickstart_coef * decay**i * mean ||mu_student - mu_teacher||^2   (held at kickstart_min)
# keeps each category near what its teacher does while the reward improves it.
# The first pilot (configs/tracker3_kickstart_c2.yaml: coefficient 2, x0.999 per iteration, floor 0.5) let PPO pull
# the student away from its teachers: the teacher term rose 0.006 -> 0.033 per action in 375 iterations and the
# in-training val of 60 clips went 0.68 -> 0.57-0.62. Here the coefficient is 10x and constant: the teacher term
# then outweighs the surrogate unless the reward's gradient is consistent.
#   motiongen train-tracker --config configs/tracker3_kickstart.yaml --max-minutes 100 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_real.yaml
output_dir: runs/tracker3_kickstart
init_from: state/tracker3_distill
max_steps: 6000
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
