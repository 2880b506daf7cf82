"""LIPRO dlp technology plugin (placeholder)."""
