# @package _global_
# Fig. 5a run long enough to test the paper's "15 robots reach 50 % entropy about 68 % sooner
# than 3": in the paper's 40 rounds no team gets there. Everything but the rounds is fig5a
# (docs/model.md §8): BAPP-TID teams of n = 3, 5, 7, 15 explorers, 20x20, T = 15, lambda = 0.9.
# Run it with `bapp-run -m experiment=fig5a_long`.
defaults:
  - fig5a                  # the fig5a preset of this folder, then these keys on top
  - _self_

experiment: fig5a_long
rounds: 400                # up to 400 rounds (the pool, explorers x rounds, grows with it)
