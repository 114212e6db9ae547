# Issue 25 (tracker third round): one policy that keeps both what the walks policy and the every-category policy
# learned. On 60 held-out val clips the walks policy (state/tracker3_walks, 2,000) holds walks 4/6, walking turns
# right 3/4 and left 3/7, runs 1/7, gestures 8/32; the every-category run (state/tracker3_real, 1,325) holds the
# raises 21/21, waves 6/8, bye 2/2, but walks 0/6 and turns right 0/4: PPO with failure-based sampling forgot the
# walks. Distillation (tracker.distill, DAgger) does not forget: each clip category keeps its teacher, the better
# of the two on val, and the student regresses onto its teacher's action in the states the student itself reaches.
# The student starts as the every-category policy, so the gestures start where they are.
# Result (docs/RESULTS.md, eleventh session): in-training val 0.58 -> 0.63-0.67 by 100 iterations, flat to 300
# (16 min); at 300 (state/tracker3_distill) 37/60 val clips, walks 11/20 (teacher 13/20), turns 18/46 (17/46).
#   motiongen train-tracker --config configs/tracker3_distill.yaml --max-minutes 100 env.threads=1 torch_threads=1
#   (re-run to resume; --resume-from state/tracker3_distill on a fresh machine)
base: tracker3_real.yaml
output_dir: runs/tracker3_distill
init_from: state/tracker3_real
max_steps: 3000
eval_interval: 50
ppo:
  algorithm:
    class_name: tracker.distill:CategoryDistillation
    num_learning_epochs: 2
    gradient_length: 4
    learning_rate: 3.0e-4
    teachers:
      - path: state/tracker3_walks
        categories: [bvh-walk, bvh-walk-turn-left, bvh-walk-turn-right, bvh-run, bvh-walk-back]
      - path: state/tracker3_real
        categories: null
