"""GTSAM window graph: factors seeded from the closed form, LM refinement, hand-off.

With :mod:`visfm_gtsam.vio` (the smoother built on it), the only gtsam importer.
"""

from .build import GraphConfig, ImuNoiseModel, WindowGraph, build_graph, gravity_aligned_rotation
from .export import HandOff, export_for_smoother
from .refine import IterationRecord, RefineConfig, RefineResult, read_state, refine

__all__ = ["GraphConfig", "ImuNoiseModel", "WindowGraph", "build_graph", "gravity_aligned_rotation",
           "HandOff", "export_for_smoother", "IterationRecord", "RefineConfig", "RefineResult", "read_state", "refine"]
