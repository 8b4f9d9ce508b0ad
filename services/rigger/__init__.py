"""The rigger service."""
