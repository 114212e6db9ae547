# Pilot for issue 25 (tracker third round): breadth after depth. The 8-walk diagnostic
# (configs/tracker3_pilot_overfit_assist.yaml, state/tracker3_overfit) holds 6/8 of its own walks at 3,175 iterations
# (2.4M samples per clip) and 5/20 held-out val walks. Here the same policy goes on with every real train walk (159,
# and their mirrors), validated on the 20 held-out val walks (not the training clips): does breadth raise the held-out
# curve faster per sample than depth did (1/20 at 1,800 -> 5/20 at 3,175)?
# Result (ninth session, iteration 1,350, 16.6M samples): 11/20 held-out val walks whole (was 5/20), 13/46 held-out
# walking turns (never trained on; was 0/46), the 8 diagnostic walks 6/8 as before; at 2,000 (24.6M): 13/20, 17/46
# and 7/8 (docs/RESULTS.md); run state at 2,000 in state/tracker3_walks.
#   motiongen train-tracker --config configs/tracker3_pilot_walks.yaml --max-minutes 125
#   motiongen train-tracker --config configs/tracker3_pilot_walks.yaml --max-steps 4000 --resume-from state/tracker3_walks
base: tracker3_pilot_overfit.yaml
output_dir: runs/tracker3_pilot_walks
init_from: state/tracker3_overfit
max_clips: null
eval_split: val
eval_clips: 20
max_steps: 3000
