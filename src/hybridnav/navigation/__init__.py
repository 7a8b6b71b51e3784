"""Navigators: controllers that turn observations into velocity commands."""
