"""bodycast.rotations' one-quaternion functions (the skeleton codec's) agree with the array ones."""
import numpy as np

from bodycast import rotations as r


def _unit(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_scalar_quaternion_functions_match_the_array_ones():
    rng = np.random.default_rng(11)
    qs, ps = _unit(rng, 200), _unit(rng, 200)
    for q, p in zip(qs, ps):
        np.testing.assert_allclose(r.qmul1(tuple(q), tuple(p)), r.qmul(q, p), atol=1e-12)
        np.testing.assert_allclose(r.qlog_deg1(*q), r.qlog_deg(q), atol=1e-9)
        v = r.qlog_deg(q)
        np.testing.assert_allclose(r.qexp_deg1(*v), r.qexp_deg(v), atol=1e-12)
        np.testing.assert_allclose(r.y_axis1(tuple(q)), r.quat_to_mat(q)[:, 1], atol=1e-12)
    assert r.qlog_deg1(0.0, 0.0, 0.0, 1.0) == (0.0, 0.0, 0.0)
    assert r.qexp_deg1(0.0, 0.0, 0.0) == (0.0, 0.0, 0.0, 1.0)


def test_scalar_shortest_arc_takes_a_onto_b_and_matches_the_array_one():
    rng = np.random.default_rng(12)
    for a, b in zip(rng.normal(size=(200, 3)), rng.normal(size=(200, 3))):
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        q = r.shortest_arc1(*a, *b)
        np.testing.assert_allclose(r.qrotate(np.array(q), a), b, atol=1e-9)
        np.testing.assert_allclose(r.rotation_error_deg(np.array(q), r.shortest_arc(a, b)), 0, atol=1e-5)
    for a in (np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])):  # opposite: a half turn
        q = r.shortest_arc1(*a, *(-a))
        assert q[3] == 0.0 and abs(np.dot(q[:3], a)) < 1e-12
        np.testing.assert_allclose(r.qrotate(np.array(q), a), -a, atol=1e-12)
