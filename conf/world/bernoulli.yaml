# Ground truth: every cell is a hazard independently with probability `density` (SPEC §1).
# The initial base cell is always safe.
hazard: bernoulli
density: 0.2               # P(cell is a hazard) (SPEC §1; the paper does not state it)
lethality_low: null        # per-cell lethality ~ U[low, high] when both are set; null = the
lethality_high: null       #   scalar top-level `lethality` for every hazard (SPEC §1)
