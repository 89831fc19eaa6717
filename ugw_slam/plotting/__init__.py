"""Figures of the sensing and mapping layers (matplotlib, `ax` first)."""
