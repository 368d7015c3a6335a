import numpy as np
import pytest
from evaluation.geometry import ball_radii, face_normals, normalization, normalize
from evaluation.nexus_cli import NexusError, last_error_line, parse_json_stdout


def test_normalization_of_a_box():
    p = np.array([[0.0, 0.0, 0.0], [4.0, 2.0, 1.0], [1.0, 1.0, 0.5]])
    centre, scale = normalization(p)
    np.testing.assert_allclose(centre, [2.0, 1.0, 0.5])
    assert scale == pytest.approx(0.5)
    n = normalize(p)
    np.testing.assert_allclose(n.min(axis=0), [-1.0, -0.5, -0.25])
    np.testing.assert_allclose(n.max(axis=0), [1.0, 0.5, 0.25])


@pytest.mark.parametrize(
    "p",
    [np.zeros((0, 3)), np.ones((4, 3)), np.array([[0.0, np.nan, 0.0], [1.0, 1.0, 1.0]]), np.zeros((3, 2))],
)
def test_normalization_rejects_bad_points(p):
    with pytest.raises(ValueError):
        normalization(p)


def test_ball_radii_scale_the_mean_distance():
    assert ball_radii(np.array([1.0, 2.0, 3.0])) == pytest.approx([3.0, 6.0, 12.0])
    assert ball_radii(np.array([1.0, np.inf, 3.0]), (1.0,)) == pytest.approx([2.0])
    with pytest.raises(ValueError):
        ball_radii(np.array([]))
    with pytest.raises(ValueError):
        ball_radii(np.zeros(3))


def test_face_normals_follow_the_winding():
    p = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [4.0, 0.0, 0.0]])
    n = face_normals(p, np.array([[0, 1, 2], [0, 2, 1], [0, 1, 3]]))
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, -1], [0, 0, 0]])


def test_nexus_messages():
    assert last_error_line("progress\nerror: reading x.ply: bad header\n") == "reading x.ply: bad header"
    assert last_error_line("thread panicked\n\n") == "thread panicked"
    assert last_error_line("") == "no message"
    assert parse_json_stdout('note\n{"cd": 0.5}\n') == {"cd": 0.5}
    with pytest.raises(NexusError):
        parse_json_stdout("nothing here")
