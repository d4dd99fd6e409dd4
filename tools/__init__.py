"""cooptrack tools package."""
