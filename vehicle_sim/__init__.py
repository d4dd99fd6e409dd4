"""cooptrack vehicle_sim package."""
