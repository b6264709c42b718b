"""SE(3), rotations, pinhole cameras and their OpenGL equivalents. Pure numpy."""
