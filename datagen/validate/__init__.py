"""Checks of an output folder's invariants, shared by `datagen validate` (datagen.jobs.validate):
the typed helpers (checks) and the BOP files (bop)."""
