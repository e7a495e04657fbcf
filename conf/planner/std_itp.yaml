# Std-ITP (SPEC §6): beam search maximising the expected drop of Shannon map entropy (SPEC §4).
# Keys, defaults and their sources: bapp.config.StdItpConfig (`bapp-run --cfg job planner=std_itp`
# prints them), e.g. planner.beam_width, the partial paths kept per step (SPEC §5).
defaults:
  - std_itp_schema
  - _self_
