# Ground truth: every cell is a hazard independently with probability `density` (docs/model.md §1).
# The initial base cell is always safe.
hazard: bernoulli
density: 0.2               # P(cell is a hazard) (docs/model.md §1; the paper does not state it)
