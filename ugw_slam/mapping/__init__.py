"""Plate mapping: beamforming map, rectangle estimate, masks, grids and coverage."""
