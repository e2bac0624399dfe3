"""Streaming video and image input/output."""
