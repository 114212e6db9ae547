# Pilot for issue 25 (tracker third round): does an assistive-force curriculum (Yu, Turk & Liu 2018) make the
# tracker learn real walks with fewer samples? The overfit diagnostic (configs/tracker3_pilot_overfit.yaml: 8 real
# train walks and their mirrors, from state/tracker3) held none of the 8 to its end after 400 iterations (4.9M
# samples; the slow elderly walk to 14.3 of 15.2 s) and 1 of 8 after 900. The same run with a virtual pelvis force
# toward the reference (tracker.env.AssistConfig), its scale annealed 1 -> 0 over iterations 0-250 and 0 from there,
# compared at iteration 400 with the same evaluation (python -m eval.tracker_eval ... --split train --categories
# bvh-walk --max-clips 8, no assist).
# Result (seventh session): no better than without the assist at 400 (docs/RESULTS.md); continued to 1,800 without it
# (--max-steps 2400 --max-minutes 95): 2/8 walks whole at 22.1M samples. Eighth session, resumed to 3,175: 6/8 whole
# at 39.0M samples (5/20 held-out val walks); run state in state/tracker3_overfit.
#   motiongen train-tracker --config configs/tracker3_pilot_overfit_assist.yaml
#   motiongen train-tracker --config configs/tracker3_pilot_overfit_assist.yaml --max-steps 4000 --resume-from state/tracker3_overfit
base: tracker3_pilot_overfit.yaml
output_dir: runs/tracker3_pilot_overfit_assist
max_steps: 401
assist_schedule: [[0, 1.0], [250, 0.0]]
