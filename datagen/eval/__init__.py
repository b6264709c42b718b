"""Scores for predictions made by models trained on datagen's data: pose errors (ADD,
ADD-S, AUC, BOP's MSSD/MSPD), mask scores (weighted F-measure, IoU, instance mIoU) and
TrInSeg's template filter."""
