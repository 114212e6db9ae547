# Issue 25 (tracker third round): the kickstart candidate (state/tracker3_kickstart_c5kl_300: real test 72.9%) has
# forgotten the scripted motions (scripted test 30.7% non-jump, 0% jump; every run since tracker3_pilot_walks.yaml
# trained on real clips only). This run adds the scripted corpus back to the training clips and gives its categories a
# third teacher: the third round's scripted-and-real policy (state/tracker3, 1,875: 70.0% non-jump, 90% jump on
# the same 300 scripted test clips). Walks, turns, runs and back-walks keep the walks teacher, and the real gestures
# keep the every-category policy. Each corpus keeps >= 30% of the samples (source_floor), and the locomotion share is
# kept. The IK references (data/references) are left out here because they were not on the machine that started it.
#   motiongen train-tracker --config configs/tracker3_kickstart_mix.yaml --max-minutes 100 env.threads=1 torch_threads=1
#   (re-run to resume; --resume-from state/tracker3_kickstart_mix on a fresh machine, after
#   `motiongen data build --out data/corpus --seed 0`)
base: tracker3_kickstart_c5kl.yaml
output_dir: runs/tracker3_kickstart_mix
init_from: state/tracker3_kickstart_c5kl_300
extra_corpora: [data/corpus]
eval_corpora: [data/bandai_g1, data/corpus]
env:
  sampling:
    source_floor: 0.3
ppo:
  algorithm:
    teachers:
      - path: state/tracker3_walks
        categories: [bvh-walk, bvh-walk-turn-left, bvh-walk-turn-right, bvh-run, bvh-walk-back]
      - path: state/tracker3_real
        categories: [bvh-bow, bvh-bye, bvh-byebye, bvh-call, bvh-dance-short, bvh-dash, bvh-guide, bvh-punch,
                     bvh-raise-up-both-hands, bvh-raise-up-left-hand, bvh-raise-up-right-hand, bvh-respond,
                     bvh-slash, bvh-walk-left, bvh-walk-right, bvh-wave-both-hands, bvh-wave-left-hand,
                     bvh-wave-right-hand]
      - path: state/tracker3
        categories: null
