# Issue 25 (tracker third round): from the walks pilot to every real motion. The breadth pilot
# (configs/tracker3_pilot_walks.yaml, state/tracker3_walks at 2,000) holds 13/20 held-out val walks and 17/46 held-out
# walking turns, but on 60 val clips of every category it keeps only 28% (raises 10-60%, waves 0/8, bows 0/2, runs
# 1/7): standing gestures fall too. Breadth generalised better per sample than depth did, so the next step widens
# the training clips to every category of the real train split (2,390 clips and their mirrors), validated on 60
# held-out val clips of every category; failure-based sampling across and within clips puts the samples where the
# policy falls.
#   motiongen train-tracker --config configs/tracker3_real.yaml --max-minutes 150 env.threads=2 torch_threads=2
#   (re-run to resume; with one core free: env.threads=1 torch_threads=1)
base: tracker3_pilot_walks.yaml
output_dir: runs/tracker3_real
init_from: state/tracker3_walks
categories: null
eval_categories: null
eval_clips: 60
max_steps: 6000
# From iteration 975: failure-based sampling had put 46% of the samples on the runs (0/7 held-out whole, at 0 and at
# 950) and taken the walks to 3% (uniform 6%); the held-out walks went 4/6 -> 0/6 and the turns 8/11 -> 3/11 while
# the raises and waves rose to 83-100%. Each category now keeps at least 0.8 x its uniform share.
env:
  sampling: {category_floor: 0.8}
