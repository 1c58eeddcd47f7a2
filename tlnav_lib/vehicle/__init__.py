"""The vehicle stage."""
