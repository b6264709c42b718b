"""parts-from-poses: part masks and part poses from datasets that already have object poses."""
