# @package _global_
# The default experiment itself, so that `experiment=default` (the value `bapp-run --help`
# and `--cfg job` show) names it: it changes nothing, and its jobs are those of `bapp-run`
# without any experiment= (the same config hash).
experiment: default
