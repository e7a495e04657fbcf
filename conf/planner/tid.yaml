# BAPP-TID (SPEC §6): a broad alpha sweep with the same selection as SIG, plus
# entropy-triggered high-fidelity deployments. With H_k the normalised map entropy after
# deployment k and dH = H_{d-1-tau} - H_{d-1}, deployment d uses a hifi robot when
# d <= d_T and dH < theta_early, or d > d_T and dH < max(eps_min, eps_max - kappa * d).
# Keys, defaults and their sources: bapp.config.TidConfig (`bapp-run --cfg job planner=tid`
# prints them): beam_width, objective, selection, alphas, tau, d_T, theta_early, eps_max,
# eps_min, kappa, trigger.
defaults:
  - tid_schema
  - _self_
