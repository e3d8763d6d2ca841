"""The tiny test models live in :mod:`gmd_ros.models.tiny`; this name keeps the tests' imports short."""
from gmd_ros.models.tiny import (TEXT_DIM, TEXT_ENCODER, GaussianDenoiser, stats,  # noqa: F401
                                 tiny_motion_model, tiny_trajectory_model)
