"""Placeholder replaced by the UML/vcan runner plugin."""
