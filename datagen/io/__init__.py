"""Readers and writers. Writers never touch pybullet."""
