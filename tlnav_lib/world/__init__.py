"""The world stage."""
