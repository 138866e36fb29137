"""Point clouds in the app: splat rendering, colours and texture per point, solver hand-off."""

from __future__ import annotations

import numpy as np
import pytest

from spfc_core.pointcloud import POINT_CLOUD_SUFFIXES, as_point_cloud
from spfc_gui import coloring, files
from spfc_gui.components import ProblemModel
from spfc_gui.solver_process import shape_from_dict, shape_to_dict

from .meshgen import icosphere

pytestmark = pytest.mark.timeout(180)


def _cloud_problem():
    """A point-cloud sphere and its upper cap as a point-cloud part."""
    mesh = icosphere(subdivisions=2)
    full = as_point_cloud(mesh, name="full")
    part_mesh, _ = mesh.submesh(mesh.vertices[:, 2] > 0.3)
    part = as_point_cloud(part_mesh, name="cap")
    return full, part


# ---- Qt-free ---------------------------------------------------------------------------------


def test_cloud_suffixes_are_shape_files() -> None:
    for suffix in POINT_CLOUD_SUFFIXES:
        assert files.is_mesh(f"scan{suffix}")


def test_solver_dict_carries_point_normals_and_file_table() -> None:
    full, _ = _cloud_problem()
    normals = full.vertices / np.linalg.norm(full.vertices, axis=1, keepdims=True)
    table = np.arange(full.n_vertices + 2, dtype=np.int64)
    table[-2:] = -1
    shape = type(full)(
        full.vertices, full.faces, name="c", point_normals=normals, file_to_vertex=table
    )
    back = shape_from_dict(shape_to_dict(shape))
    assert back.is_point_cloud
    np.testing.assert_array_equal(back.point_normals, normals)
    np.testing.assert_array_equal(back.file_to_vertex, table)


def test_sample_texture_matches_the_texture_orientation() -> None:
    image = np.zeros((4, 2, 3), dtype=np.uint8)
    image[0, 1] = (255, 0, 0)  # top right: u = 1, v = 1
    image[3, 0] = (0, 255, 0)  # bottom left: u = 0, v = 0
    uv = np.array([[1.0, 1.0], [0.0, 0.0], [0.9, 0.95]])
    rgb = coloring.sample_texture(image, uv)
    assert rgb.dtype == np.uint8 and rgb.shape == (3, 3)
    np.testing.assert_array_equal(rgb, [[255, 0, 0], [0, 255, 0], [255, 0, 0]])


def test_summary_counts_points() -> None:
    full, part = _cloud_problem()
    model = ProblemModel()
    model.set_problem(full, [part])
    assert f"{full.n_vertices:,} points" in model.summary()


# ---- window ----------------------------------------------------------------------------------


@pytest.mark.gui
def test_point_clouds_show_as_splats_with_transfer_colours(qtbot) -> None:
    from spfc_gui._qt.main_window import MainWindow
    from spfc_gui._qt.views import MESH_ACTOR, POINT_SIZE

    full, part = _cloud_problem()
    model = ProblemModel()
    model.set_problem(full, [part])
    window = MainWindow(model)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    window.render_all()
    views = [window.full_view, *window.parts_grid.views]
    for view, shape in zip(views, [full, part], strict=True):
        prop = view.plotter.actors[MESH_ACTOR].prop
        assert prop.render_points_as_spheres
        assert prop.point_size == POINT_SIZE
        assert prop.culling == "none" and not view.culling
        assert view.plotter.mesh.n_points == shape.n_vertices
        assert view.plotter.mesh.n_cells == shape.n_vertices  # one vertex cell per point
        assert f"{shape.n_vertices:,} points" in view.title.text()

    # colour transfer: the part's points take the colours of their matched full points
    nearest = np.array(
        [np.argmin(np.linalg.norm(full.vertices - p, axis=1)) for p in part.vertices]
    )
    display = window.display
    display.show_transfer([nearest], key="test")
    part_rgb = np.asarray(window.parts_grid.views[0].mesh.point_data["rgb"])
    full_rgb = np.asarray(window.full_view.mesh.point_data["rgb"])
    np.testing.assert_array_equal(part_rgb, full_rgb[nearest])
    assert len(np.unique(part_rgb, axis=0)) > 10  # a colour field, not the plain part colour

    # texture transfer: sampled per point (splats take no texture), still shown as rgb
    display.transfer = "texture"
    display.show_transfer([nearest], key="test-tex")
    view = window.parts_grid.views[0]
    assert view.mode == "rgb"
    expected = coloring.sample_texture(display.texture.to_array(), display.uv_full[nearest])
    np.testing.assert_array_equal(np.asarray(view.mesh.point_data["rgb"]), expected)
    assert view.plotter.actors[MESH_ACTOR].prop.render_points_as_spheres
