# A team of explorers, one per equal-angle sector around the base, fixed base (docs/model.md §7, fig5a).
explorers: 5               # robots deployed per round, one per sector (docs/model.md §7)
hifi_pool: 20              # high-fidelity robots available to the TID trigger (docs/model.md §6)
hifi_reusable: false       # true: a hifi robot that returns goes back to the pool (docs/model.md)
pool: null                 # r_total of BAPP-SIG; null = explorers * rounds (docs/model.md §7)
partition: radial          # none | radial | entropy_balanced (docs/model.md §7)
partition_offset: 0.0      # angle (radians) where the first sector starts (docs/model.md §7)
relocate: false            # mobile base relocation off
