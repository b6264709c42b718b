"""Renderers. They never write files."""
