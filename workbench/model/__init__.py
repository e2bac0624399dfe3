"""The morphable face model: SFM loader, landmark scheme, expression bases."""

from workbench.model.sfm import FaceModel, default_model_dir, load_model

__all__ = ["FaceModel", "default_model_dir", "load_model"]
