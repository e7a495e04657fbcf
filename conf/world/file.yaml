# Ground truth read from a file (docs/model.md §1): a CSV (comma-separated 0/1, one grid row per line)
# or a .npy array of 0/1 shaped grid.rows x grid.cols. The same map is used in every trial.
# Usage: bapp-run world=file world.file=/path/to/map.csv grid.rows=.. grid.cols=..
hazard: file
file: null                 # path of the map; relative paths are relative to where you ran bapp-run
