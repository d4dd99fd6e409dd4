"""cooptrack protocol package."""
