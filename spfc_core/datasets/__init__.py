"""Ground-truth files, benchmark layouts and the multi-part problem generator.

One concept per module; every public name is re-exported here, so
``from spfc_core.datasets import X`` is the import to use.

=========================================  ===================================================
:mod:`~spfc_core.datasets.groundtruth`     :class:`GroundTruth` and the ``.baryc_gt``,
                                           ``.vts`` and ``.map`` readers/writers (index
                                           conventions in its docstring)
:mod:`~spfc_core.datasets.layouts`         the SHREC'16 partial and FAUST_r folder layouts
:mod:`~spfc_core.datasets.multipart`       cutting shapes into pieces, :class:`MultiPartProblem`
                                           and the benchmark problem generators
:mod:`~spfc_core.datasets.splits`          the evaluation regime: :func:`split_of` says
                                           whether a problem is in the dev or the test split
=========================================  ===================================================
"""

from __future__ import annotations

from .groundtruth import (
    BARY_SUM_TOL,
    GroundTruth,
    file_vertex_count,
    load_ground_truth,
    load_vts_pair,
    read_baryc_gt,
    read_map,
    read_mesh_file_faces,
    read_off_faces,
    read_vts,
    vts_map,
    write_baryc_gt,
    write_map,
    write_vts,
)
from .layouts import FaustR, PartialPair, Shrec16Partial, default_data_root
from .multipart import (
    MultiPartProblem,
    face_adjacency_graph,
    faust_cut,
    faust_multipart,
    faust_problem_name,
    gt_image_region,
    make_multipart,
    piece_faces_submesh,
    punch_holes,
    shrec16_multipart,
    split_into_pieces,
)
from .splits import SPLITS, check_split, select_split, shape_split, split_of

__all__ = [
    "BARY_SUM_TOL",
    "SPLITS",
    "FaustR",
    "GroundTruth",
    "MultiPartProblem",
    "PartialPair",
    "Shrec16Partial",
    "default_data_root",
    "face_adjacency_graph",
    "check_split",
    "faust_cut",
    "faust_multipart",
    "faust_problem_name",
    "file_vertex_count",
    "gt_image_region",
    "load_ground_truth",
    "load_vts_pair",
    "make_multipart",
    "piece_faces_submesh",
    "punch_holes",
    "read_baryc_gt",
    "read_map",
    "read_mesh_file_faces",
    "read_off_faces",
    "read_vts",
    "select_split",
    "shape_split",
    "shrec16_multipart",
    "split_into_pieces",
    "split_of",
    "vts_map",
    "write_baryc_gt",
    "write_map",
    "write_vts",
]
