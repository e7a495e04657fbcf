# A team of explorers, one per equal-angle sector around the base, fixed base (SPEC §7, fig5a).
explorers: 5               # robots deployed per round, one per sector (SPEC §7)
hifi_pool: 20              # high-fidelity robots available to the TID trigger (SPEC §6)
hifi_reusable: false       # true: a hifi robot that returns goes back to the pool (docs/model.md)
pool: null                 # r_total of BAPP-SIG; null = explorers * rounds (SPEC §7)
partition: radial          # none | radial | entropy_balanced (SPEC §7)
partition_offset: 0.0      # angle (radians) where the first sector starts (SPEC §7)
relocate: false            # mobile base relocation off
