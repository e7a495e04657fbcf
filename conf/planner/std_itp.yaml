# Std-ITP (SPEC §6): beam search maximising the expected drop of Shannon map entropy (SPEC §4).
name: std_itp
beam_width: 64             # partial paths kept per step of the beam search (SPEC §5)
