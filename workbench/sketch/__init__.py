"""Sketch mapping (paper sec. 5): strokes to landmark groups (HMM + Viterbi) and landmark deformation (eq. 7)."""
