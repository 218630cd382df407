"""Demonstrations run from the command line."""
