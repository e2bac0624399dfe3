"""Streaming edits: an identity edit applied to frames as they arrive (paper sec. 9.1)."""
