"""cooptrack gcs package."""
