"""Rasterisation of the model mesh into images."""
