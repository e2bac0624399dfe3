"""Sketch mapping (paper sec. 5): strokes to landmark groups (HMM + Viterbi) and landmark deformation (eq. 7).

A :class:`Sketch` is what the user drew on one frame (a stroke file,
:func:`load_sketch`). :func:`map_strokes` (:func:`map_sketch` on one
frame's landmarks) matches its strokes to landmark groups (:class:`HMMMatcher`, or any :class:`StrokeMatcher` plugin from
:func:`load_matcher`) and deforms each matched group towards its stroke
(:func:`deform_group`, eq. 7): a :class:`SketchEdit` (its file:
:func:`load_sketch_edit`). The stroke distance
d(S, G) is computed in face-normalised coordinates (:func:`face_frame`,
:func:`normalise`, :func:`stroke_distance`); :func:`generate_sketch` draws
synthetic strokes for the benchmark.
"""

from workbench.protocols import StrokeMatcher
from workbench.sketch.deform import WEIGHT, deform_group, segment_angle_error
from workbench.sketch.sketch_edit import SketchEdit, load_sketch_edit, map_sketch, map_strokes
from workbench.sketch.generate import GeneratedSketch, generate_sketch
from workbench.sketch.keypoints import denormalise, face_frame, normalise, resample, stroke_distance
from workbench.sketch.mapping import (
    SIGMA,
    HMMMatcher,
    StrokeMatch,
    distance_matrix,
    emission,
    load_matcher,
    transition_matrix,
    viterbi,
)
from workbench.sketch.strokes import Sketch, Stroke, check_sketch, load_sketch, parse_sketch, stroke_problem

__all__ = [
    "GeneratedSketch", "HMMMatcher", "SIGMA", "Sketch", "SketchEdit", "Stroke", "StrokeMatch", "StrokeMatcher",
    "WEIGHT", "check_sketch", "deform_group", "denormalise", "distance_matrix", "emission", "face_frame",
    "generate_sketch", "load_matcher", "load_sketch", "load_sketch_edit", "map_sketch", "map_strokes", "normalise",
    "parse_sketch",
    "resample", "segment_angle_error", "stroke_distance", "stroke_problem", "transition_matrix", "viterbi",
]
