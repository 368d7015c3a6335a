from collections import defaultdict

import numpy as np

from flat_edges import count_flat_edges

# a rhombus long along x: 1-3 is its short, Delaunay diagonal
RHOMBUS = np.array([[-2.0, 0.0, 0.0], [0.0, -1.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def counts_of(vertices, faces, degrees=10.0):
    counts = defaultdict(int)
    count_flat_edges(vertices, np.array(faces), np.radians(degrees), counts)
    return counts


def test_the_short_diagonal_of_a_flat_rhombus_is_delaunay_and_the_long_one_is_not():
    short = counts_of(RHOMBUS, [[0, 1, 3], [1, 2, 3]])
    long = counts_of(RHOMBUS, [[0, 1, 2], [0, 2, 3]])
    assert (short["flat_convex"], short["delaunay"], short["shorter"]) == (1, 1, 1)
    assert (long["flat_convex"], long["delaunay"], long["shorter"]) == (1, 0, 0)


def test_a_fold_past_the_angle_is_not_counted():
    folded = RHOMBUS.copy()
    folded[[1, 3], 2] = 1.0  # lifts the ends of 1-3 into a ridge of about 90 degrees
    assert counts_of(folded, [[0, 1, 3], [1, 2, 3]])["flat_convex"] == 0


def test_a_square_is_a_tie():
    square = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    c = counts_of(square, [[0, 1, 2], [0, 2, 3]])
    assert (c["flat_convex"], c["tie"], c["delaunay"]) == (1, 1, 1)
