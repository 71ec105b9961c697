# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.shape.histogram import HistogramParams as HistogramParams
from surfanim.shape.histogram import close_holes as close_holes
from surfanim.shape.histogram import database_histograms as database_histograms
from surfanim.shape.histogram import frame_anchor as frame_anchor
from surfanim.shape.histogram import frame_heading as frame_heading
from surfanim.shape.histogram import frame_histogram as frame_histogram
from surfanim.shape.histogram import weld as weld
from surfanim.shape.similarity import pair_angle as pair_angle
from surfanim.shape.similarity import shift_to_angle as shift_to_angle
from surfanim.shape.similarity import similarity_matrix as similarity_matrix
from surfanim.shape.similarity import similarity_matrix_direct as similarity_matrix_direct
from surfanim.shape.voxel import voxelize as voxelize

__all__ = [
    "HistogramParams",
    "close_holes",
    "database_histograms",
    "frame_anchor",
    "frame_heading",
    "frame_histogram",
    "pair_angle",
    "shift_to_angle",
    "similarity_matrix",
    "similarity_matrix_direct",
    "voxelize",
    "weld",
]
