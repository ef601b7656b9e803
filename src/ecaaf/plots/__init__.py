"""Figures only (matplotlib, headless Agg backend); algorithms never plot."""
