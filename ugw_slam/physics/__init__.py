"""Lamb-wave physics: material, dispersion, excitation and the propagation model."""
