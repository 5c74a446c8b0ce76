"""Regime maps: where the paper's pieces matter, the claims over draws, and their report section."""
