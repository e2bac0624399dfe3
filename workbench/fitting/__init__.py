"""Model fitting (paper sec. 4): landmark tracking, identity, per-frame expression and pose."""
