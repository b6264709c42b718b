"""TransMixup: few-shot instance data by alpha-blended copy-paste (TrInSeg, Alg. 1)."""
