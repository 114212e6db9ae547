# Pilot for issue 25 (tracker third round): a KL target sized to the bounded action std. With the std bound at 0.15
# the adaptive schedule has held the learning rate at 1.7e-5 - 5.9e-5 (configured 1e-3) through all of the third
# round (TensorBoard Optimizer/learning_rate, iterations 0-1450): the KL of a mean step grows as 1/std^2, so
# desired_kl 0.01 (mjlab's, whose std stays near 0.5-1) allows a step 3-7x shorter here. 0.05 allows about the mean
# step that 0.01 allows at std 0.33. Val real stayed flat at ~50% from iteration 450. The std bound stays at 0.15
# (tracker3.yaml halved it at 1500, which would undo the larger target; since adopted there, with this target).
#   motiongen train-tracker --config configs/tracker3_pilot_kl.yaml --resume-from state/tracker3
base: tracker3.yaml
output_dir: runs/tracker3_pilot_kl
std_schedule: [[0, 0.15]]
ppo:
  algorithm: {desired_kl: 0.05}
