# Issue 25 (tracker third round): PPO from the distilled student with the teachers still in the loss (kickstarting,
# Schmitt et al. 2018). Distillation (configs/tracker3_distill.yaml) can only reach its teachers: each category is
# labelled by the policy that tracked it best (walks: state/tracker3_walks; everything else: state/tracker3_real),
# and the student regresses onto them. PPO on its own had forgotten the walks once its samples moved to what failed
# then (walks 13/20 -> 1/20). Here the reward takes the student past its teachers, and the teacher term
#   kickstart_coef * decay**i * mean ||mu_student - mu_teacher||^2   (held at kickstart_min)
# keeps each category near what its teacher does while the reward improves it. The coefficient starts where the
# teacher term is about the size of PPO's surrogate at the student's distillation error (~0.01-0.02 per action) and
# halves in ~700 iterations; the floor keeps a pull toward the teachers for the whole run.
#   motiongen train-tracker --config configs/tracker3_kickstart_c2.yaml --max-minutes 100 env.threads=1 torch_threads=1
#   (re-run to resume)
base: tracker3_real.yaml
output_dir: runs/tracker3_kickstart_c2
init_from: state/tracker3_distill
max_steps: 6000
ppo:
  algorithm:
    class_name: tracker.distill:KickstartPPO
    kickstart_coef: 2.0
    kickstart_decay: 0.999
    kickstart_min: 0.5
    teachers:
      - path: state/tracker3_walks
        categories: [bvh-walk, bvh-walk-turn-left, bvh-walk-turn-right, bvh-run, bvh-walk-back]
      - path: state/tracker3_real
        categories: null
