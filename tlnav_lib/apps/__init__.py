"""The apps stage."""
