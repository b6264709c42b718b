"""Synthetic scenes: physics drop, environments, cameras, depth noise, the render job."""
