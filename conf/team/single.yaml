# One explorer robot per round (docs/model.md §8 fig3).
explorers: 1               # robots deployed per round (docs/model.md §7)
hifi_pool: 20              # high-fidelity robots available to the TID trigger (docs/model.md §6)
hifi_reusable: false       # true: a hifi robot that returns goes back to the pool (docs/model.md)
pool: null                 # r_total of BAPP-SIG; null = explorers * rounds (docs/model.md §7)
relocate: false            # mobile base relocation off
