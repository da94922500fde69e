"""Estimation and recognition service of DigiTact."""
