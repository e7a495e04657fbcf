# BAPP-TID (SPEC §6): a broad alpha sweep with the same selection as SIG, plus
# entropy-triggered high-fidelity deployments. With H_k the normalised map entropy after
# deployment k and dH = H_{d-1-tau} - H_{d-1}, deployment d uses a hifi robot when
# d <= d_T and dH < theta_early, or d > d_T and dH < max(eps_min, eps_max - kappa * d).
name: tid
beam_width: 64             # partial paths kept per step of the beam search (SPEC §5)
objective: be_prior        # behavioural objective: be_prior | be_literal | shannon (SPEC §4)
selection: shannon         # score used to pick among the per-alpha paths: shannon | own (SPEC §6)
alphas: [0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0]  # the broad alpha sweep (SPEC §6)
tau: 3                     # window (deployments) of the entropy-progress test (SPEC §6)
d_T: 20                    # last deployment of the early phase (SPEC §6)
theta_early: 0.01          # early-phase threshold on the entropy drop (SPEC §6)
eps_max: 0.01              # late-phase threshold starts here ... (SPEC §6)
eps_min: 0.002             # ... and never goes below this (SPEC §6)
kappa: 1.0e-4              # ... falling by kappa per deployment (SPEC §6)
trigger: true              # entropy-triggered hifi deployments on/off (ablation)
