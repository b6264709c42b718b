"""Run layer: independent items, per-item seeds, done records, process pool, resume."""
