# Ground truth: `count` disc-shaped hazard blobs of `radius` cells at random centres (docs/model.md §1).
hazard: clusters
count: 3                   # number of blobs
radius: 1.5                # blob radius in cells
