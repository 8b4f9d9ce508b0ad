"""The sensor service."""
