"""The logic stage."""
