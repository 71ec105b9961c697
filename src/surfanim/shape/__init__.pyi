# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.shape.histogram import HistogramParams as HistogramParams
from surfanim.shape.histogram import close_holes as close_holes
from surfanim.shape.histogram import database_histograms as database_histograms
from surfanim.shape.histogram import frame_anchor as frame_anchor
from surfanim.shape.histogram import frame_heading as frame_heading
from surfanim.shape.histogram import frame_histogram as frame_histogram
from surfanim.shape.histogram import weld as weld
from surfanim.shape.proximity import closest_points as closest_points
from surfanim.shape.reconstruct import SurfaceTruth as SurfaceTruth
from surfanim.shape.reconstruct import load_truth as load_truth
from surfanim.shape.reconstruct import reconstruct_frame as reconstruct_frame
from surfanim.shape.reconstruct import reconstruct_sequence as reconstruct_sequence
from surfanim.shape.reconstruct import write_truth as write_truth
from surfanim.shape.similarity import pair_angle as pair_angle
from surfanim.shape.similarity import shift_to_angle as shift_to_angle
from surfanim.shape.similarity import similarity_matrix as similarity_matrix
from surfanim.shape.similarity import similarity_matrix_direct as similarity_matrix_direct
from surfanim.shape.voxel import voxelize as voxelize

__all__ = [
    "HistogramParams",
    "SurfaceTruth",
    "close_holes",
    "closest_points",
    "database_histograms",
    "frame_anchor",
    "frame_heading",
    "frame_histogram",
    "load_truth",
    "pair_angle",
    "reconstruct_frame",
    "reconstruct_sequence",
    "shift_to_angle",
    "similarity_matrix",
    "similarity_matrix_direct",
    "voxelize",
    "weld",
    "write_truth",
]
