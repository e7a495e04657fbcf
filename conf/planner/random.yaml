# Random baseline (SPEC §6): a uniformly random self-avoiding walk of T steps within the
# robot's region. It reads no key; its schema is bapp.config.RandomConfig.
defaults:
  - random_schema
  - _self_
