"""Labels (masks, boxes, visibility, part poses) derived from rendered ids. No I/O."""
