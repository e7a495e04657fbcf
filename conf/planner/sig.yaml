# BAPP-SIG, the paper's Algorithm 1 (SPEC §6): alpha-hat = alpha_min + (alpha_max - alpha_min)
# * r_lost / r_total; plan one path per alpha in {alpha-hat - epsilon, ..., alpha-hat + epsilon}
# (step delta, clipped at alpha_floor) and deploy the one with the best selection score.
name: sig
beam_width: 64             # partial paths kept per step of the beam search (SPEC §5)
objective: be_prior        # behavioural objective: be_prior | be_literal | shannon (SPEC §4)
selection: shannon         # score used to pick among the per-alpha paths: shannon | own (SPEC §6)
alpha_min: 0.3             # alpha-hat when no robot has been lost yet (SPEC §6)
alpha_max: 1.5             # alpha-hat when every robot of the pool has been lost (SPEC §6)
epsilon: 0.2               # half-width of the alpha sweep around alpha-hat (SPEC §6)
delta: 0.1                 # step of the alpha sweep (SPEC §6)
alpha_floor: 0.05          # sweep values are clipped to >= alpha_floor (SPEC §6)
alpha_schedule: loss       # loss = alpha-hat follows the losses; fixed = stays at alpha_min (ablation)
