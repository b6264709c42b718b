# BOP obj_id -> part spec name, per BOP dataset (the dataset folder's name).
# ycbv: the 21 YCB-Video objects; BOP ycbv obj_id k is YCB-Video class k (classes.txt order).
# Datasets not listed map obj_id to the spec whose `id` equals it; --id-map FILE overrides.
ycbv:
  1: 002_master_chef_can
  2: 003_cracker_box
  3: 004_sugar_box
  4: 005_tomato_soup_can
  5: 006_mustard_bottle
  6: 007_tuna_fish_can
  7: 008_pudding_box
  8: 009_gelatin_box
  9: 010_potted_meat_can
  10: 011_banana
  11: 019_pitcher_base
  12: 021_bleach_cleanser
  13: 024_bowl
  14: 025_mug
  15: 035_power_drill
  16: 036_wood_block
  17: 037_scissors
  18: 040_large_marker
  19: 051_large_clamp
  20: 052_extra_large_clamp
  21: 061_foam_brick
