"""The parts of bench/sim2real.py: `data` (synthetic and real frames as network inputs, the
cached render, parts-from-poses and bake-textures runs), `net` (the U-Net, training,
prediction), `score` (IoU / mIoU from per-frame counts, the printed table, the figure,
the comparison of two runs)."""
