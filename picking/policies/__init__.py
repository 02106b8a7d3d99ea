"""Policies that choose a primitive, a pixel and its parameters from a heightmap."""
