import numpy as np
import pytest

pytest.importorskip("matplotlib")
from evaluation.render import Panel, render_row, to_view  # noqa: E402


def test_view_is_a_rotation_with_y_up():
    basis = to_view(np.eye(3))
    assert np.linalg.det(basis) == pytest.approx(1.0)
    np.testing.assert_allclose(to_view(np.array([[0.0, 1.0, 0.0]])), [[0.0, 0.0, 1.0]])


def test_render_writes_a_png(tmp_path):
    tet = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    path = tmp_path / "row.png"
    render_row([Panel("points", tet), Panel("mesh", tet, faces), Panel("x", note="failed")], path, "t")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width = int.from_bytes(data[16:20], "big")
    assert width == 3 * 260
