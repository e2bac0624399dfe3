"""Small shared pieces: errors, atomic output, camera projection, rotations."""
