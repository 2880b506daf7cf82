"""LIPRO fff technology plugin (placeholder)."""
