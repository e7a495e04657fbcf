# BAPP-SIG, the paper's Algorithm 1 (SPEC §6): alpha-hat = alpha_min + (alpha_max - alpha_min)
# * r_lost / r_total; plan one path per alpha in {alpha-hat - epsilon, ..., alpha-hat + epsilon}
# (step delta, clipped at alpha_floor) and deploy the one with the best selection score.
# Keys, defaults and their sources: bapp.config.SigConfig (`bapp-run --cfg job planner=sig`
# prints them): beam_width, objective, selection, alpha_min, alpha_max, epsilon, delta,
# alpha_floor, alpha_schedule.
defaults:
  - sig_schema
  - _self_
