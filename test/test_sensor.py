"""Obstacles and the range sensor against analytic geometry and a brute-force ray march."""

import math

import numpy as np
import pytest

from robofish_ros.core.obstacles import BIG, nearest_direction, raycast, sdf_circles, sdf_rects
from robofish_ros.core.sensor import RangeSensor


def one(arr):
    return np.asarray(arr, float)[None]


CIRCLES = one([[2.0, 0.3, 0.5], [0.0, -3.0, 0.4]])
CMASK = np.array([[True, True]])
RECTS = one([[3.0, 2.0, 0.4, 1.2, 0.6], [-2.5, 0.0, 1.0, 0.3, 0.0]])
RMASK = np.array([[True, True]])


def march(ox, oy, ang, max_range, step=1e-4):
    """Independent solver: walk along the ray until a signed distance turns negative."""
    ts = np.arange(0.0, max_range, step)
    px = (ox + ts * math.cos(ang))[None]
    py = (oy + ts * math.sin(ang))[None]
    d = np.minimum(sdf_circles(px, py, CIRCLES, CMASK).min(axis=2), sdf_rects(px, py, RECTS, RMASK).min(axis=2))[0]
    inside = np.flatnonzero(d <= 0.0)
    return ts[inside[0]] if len(inside) else max_range


def test_circle_beam_matches_closed_form():
    # straight at a circle centred on the beam: distance = centre distance - radius
    d = raycast(np.array([0.0]), np.array([0.3]), np.array([[0.0]]), CIRCLES, CMASK, RECTS[:, :0], RMASK[:, :0], 4.0)
    assert d[0, 0] == pytest.approx(2.0 - 0.5, abs=1e-12)
    # an oblique beam: t = b - sqrt(r^2 - h^2) with h the miss distance
    ang = 0.15
    d = raycast(np.array([0.0]), np.array([0.3]), np.array([[ang]]), CIRCLES, CMASK, RECTS[:, :0], RMASK[:, :0], 4.0)
    proj = 2.0 * math.cos(ang)
    miss = abs(2.0 * math.sin(ang))
    assert d[0, 0] == pytest.approx(proj - math.sqrt(0.5 ** 2 - miss ** 2), abs=1e-12)


def test_rect_beam_matches_closed_form():
    # axis-aligned bar at x = -2.5 +- 0.5 seen from the origin looking back (-x): hits its face x = -2.0
    d = raycast(np.array([0.0]), np.array([0.0]), np.array([[math.pi]]), CIRCLES[:, :0], CMASK[:, :0], RECTS, RMASK, 4.0)
    assert d[0, 0] == pytest.approx(2.0, abs=1e-12)
    # a beam that passes the bar's end misses it
    d = raycast(np.array([0.0]), np.array([0.2]), np.array([[math.pi]]), CIRCLES[:, :0], CMASK[:, :0], RECTS[:, 1:], RMASK[:, 1:], 4.0)
    assert d[0, 0] == 4.0


@pytest.mark.parametrize("ang", np.linspace(-math.pi, math.pi, 37))
def test_raycast_matches_ray_march(ang):
    o = (0.2, 0.1)
    d = raycast(np.array([o[0]]), np.array([o[1]]), np.array([[ang]]), CIRCLES, CMASK, RECTS, RMASK, 4.0)[0, 0]
    assert d == pytest.approx(march(*o, ang, 4.0), abs=2e-4)


def test_sensor_beams_span_180_deg_and_noise_is_seeded():
    s = RangeSensor.from_config()
    assert s.beams == 11 and s.max_range == 4.0
    np.testing.assert_allclose(s.offsets[[0, 5, 10]], [-math.pi / 2, 0.0, math.pi / 2])
    x, y, psi = np.array([0.0]), np.array([0.3]), np.array([0.0])
    clean = s.read(x, y, psi, CIRCLES, CMASK, RECTS, RMASK, None)
    # nose-mounted: the centre beam starts mount_forward ahead of the CoM
    # readings are float32 (what LaserScan carries): exact to float32 rounding, and exactly float32 values
    assert clean[0, 5] == pytest.approx(2.0 - 0.5 - s.mount_forward, abs=2e-7)
    assert np.array_equal(clean, clean.astype(np.float32).astype(np.float64))
    n1 = s.read(x, y, psi, CIRCLES, CMASK, RECTS, RMASK, np.random.default_rng(3).standard_normal((1, 11)))
    n2 = s.read(x, y, psi, CIRCLES, CMASK, RECTS, RMASK, np.random.default_rng(3).standard_normal((1, 11)))
    np.testing.assert_array_equal(n1, n2)
    assert 0 < np.abs(n1 - clean).max() < 5 * s.noise_std + 1e-12
    assert n1.min() >= 0.0 and n1.max() <= s.max_range


def test_signed_distances():
    px, py = np.array([[2.0, 2.0, 3.0]]), np.array([[0.3, 1.3, 2.0]])
    d = sdf_circles(px, py, CIRCLES[:, :1], CMASK[:, :1])[0, :, 0]
    np.testing.assert_allclose(d, [-0.5, 0.5, math.hypot(1.0, 1.7) - 0.5])
    # rectangle corner region: Euclidean distance to the corner; inside: minus the depth
    r = one([[0.0, 0.0, 2.0, 1.0, 0.0]])
    m = np.array([[True]])
    d = sdf_rects(np.array([[2.0, 0.0, 0.5]]), np.array([[1.5, 0.0, 0.0]]), r, m)[0, :, 0]
    np.testing.assert_allclose(d, [math.hypot(1.0, 1.0), -0.5, -0.5])
    # rotation: a bar rotated by 90 deg swaps its extents
    r90 = one([[0.0, 0.0, 2.0, 1.0, math.pi / 2]])
    d = sdf_rects(np.array([[0.0]]), np.array([[1.5]]), r90, m)[0, 0, 0]
    assert d == pytest.approx(0.5)
    # unused slots report BIG
    assert sdf_circles(px, py, CIRCLES, np.array([[False, False]])).min() == BIG


def test_nearest_direction_points_at_the_surface():
    d, ux, uy = nearest_direction(np.array([2.0]), np.array([1.5]), CIRCLES, CMASK, RECTS[:, :0], RMASK[:, :0])
    assert d[0] == pytest.approx(1.2 - 0.5)
    np.testing.assert_allclose([ux[0], uy[0]], [0.0, -1.0], atol=1e-12)


def test_unused_slots_change_no_bit_of_a_ray_a_direction_or_a_clearance():
    """Padding left out (obstacles.used_slots) must give exactly what the padded arrays give: 16 fish, each
    with its own obstacles in some of 6 + 6 slots (some fish none), the unused slots full of obstacles
    that would be hit (they must be ignored), against the same fish one at a time with only its own."""
    from robofish_ros.core.observation import com_clearance, hull_clearance
    from robofish_ros.core import params
    from robofish_ros.core.config import default

    rng = np.random.default_rng(3)
    n, k = 16, 6
    circles = np.column_stack([rng.uniform(-3, 3, (n * k, 2)), rng.uniform(0.2, 0.8, n * k)]).reshape(n, k, 3)
    rects = np.column_stack([rng.uniform(-3, 3, (n * k, 2)), rng.uniform(0.2, 1.5, (n * k, 2)),
                             rng.uniform(-3, 3, n * k)]).reshape(n, k, 5)
    cmask = rng.random((n, k)) < 0.3
    rmask = rng.random((n, k)) < 0.3
    cmask[:, 4:] = rmask[:, 5:] = False  # slots no fish uses
    cmask[3] = rmask[3] = False          # a fish with no obstacle at all
    x, y, psi = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-np.pi, np.pi, n)
    ang = psi[:, None] + np.linspace(-np.pi / 2, np.pi / 2, 11)[None]
    joints = rng.uniform(-0.5, 0.5, (n, 2))
    P = params.pack(default())
    got = raycast(x, y, ang, circles, cmask, rects, rmask, 4.0)
    got_near = nearest_direction(x, y, circles, cmask, rects, rmask)
    got_com = com_clearance(x, y, circles, cmask, rects, rmask)
    got_hull = hull_clearance(x, y, psi, joints, circles, cmask, rects, rmask, P, 0.05)
    for b in range(n):
        c, r = circles[b:b + 1, cmask[b]], rects[b:b + 1, rmask[b]]
        cm, rm = np.ones((1, c.shape[1]), bool), np.ones((1, r.shape[1]), bool)
        s = slice(b, b + 1)
        assert np.array_equal(raycast(x[s], y[s], ang[s], c, cm, r, rm, 4.0), got[s])
        for part, whole in zip(nearest_direction(x[s], y[s], c, cm, r, rm), got_near):
            assert np.array_equal(part, whole[s])
        assert np.array_equal(com_clearance(x[s], y[s], c, cm, r, rm), got_com[s])
        assert np.array_equal(hull_clearance(x[s], y[s], psi[s], joints[s], c, cm, r, rm, P, 0.05), got_hull[s])
    assert (got < 4.0).any() and (got == 4.0).any()  # rays that hit and rays that miss
    assert got_com[3] == BIG and (got_com < BIG).sum() > 10


def test_used_slots_keeps_exactly_the_slots_some_fish_uses():
    from robofish_ros.core.obstacles import used_slots

    shapes = np.arange(2 * 4 * 3, dtype=float).reshape(2, 4, 3)
    mask = np.array([[True, False, False, True], [False, False, False, True]])
    got, got_mask = used_slots(shapes, mask)
    assert np.array_equal(got, shapes[:, [0, 3]]) and np.array_equal(got_mask, mask[:, [0, 3]])
    assert used_slots(shapes, np.zeros((2, 4), bool))[0].shape == (2, 0, 3)
    full = np.ones((2, 4), bool)
    assert used_slots(shapes, full)[0] is shapes
    assert used_slots(shapes[:, :0], full[:, :0])[0].shape == (2, 0, 3)
    one = used_slots(shapes[:, :1], np.zeros((2, 1), bool))  # a single slot, unused
    assert one[0].shape == (2, 0, 3) and one[1].shape == (2, 0)


def _ray(ox, oy, ang, circles=(), rects=()):
    c = np.asarray(circles, float).reshape(1, -1, 3)
    r = np.asarray(rects, float).reshape(1, -1, 5)
    return raycast(np.array([ox]), np.array([oy]), np.array([[ang]]), c, np.ones(c.shape[:2], bool), r,
                   np.ones(r.shape[:2], bool), 4.0)[0, 0]


def test_rays_at_the_edges_of_each_case():
    """The boundaries of the closed forms, each worked out by hand: a ray from a circle's surface (either
    way: on the surface reads 0, as inside), a tangent ray (it touches: a hit), a ray along a rectangle's
    edge (parallel to a slab, on its boundary: a hit), a ray whose direction has an exactly zero
    component in a rectangle's frame (a square turned 3 pi / 4 seen at pi / 4), and rays from inside a
    rectangle and from its face looking away (0)."""
    assert _ray(1.5, 0.0, 0.0, circles=[(2.0, 0.0, 0.5)]) == 0.0       # on the surface, looking in
    assert _ray(1.5, 0.0, math.pi, circles=[(2.0, 0.0, 0.5)]) == 0.0   # on the surface, looking out
    assert _ray(0.0, 0.0, 0.0, circles=[(2.0, 1.0, 1.0)]) == 2.0       # tangent at (2, 0): b^2 = c exactly
    assert _ray(1.2, 0.0, 0.0, circles=[(2.0, 0.0, 0.5)]) == pytest.approx(0.3, abs=1e-12)  # outside, close
    assert _ray(0.0, 0.0, 0.0, rects=[(2.0, 0.5, 1.0, 1.0, 0.0)]) == 1.5  # along the bottom edge y = 0
    assert _ray(0.0, 0.0, 0.0, rects=[(2.0, 0.0, 1.0, 1.0, -math.pi / 2)]) == pytest.approx(1.5, abs=1e-12)
    square = (2.0, 2.0, 1.0, 1.0, 3 * math.pi / 4)
    assert math.cos(square[4]) * math.cos(math.pi / 4) + math.sin(square[4]) * math.sin(math.pi / 4) == 0.0
    assert _ray(0.0, 0.0, math.pi / 4, rects=[square]) == pytest.approx(math.hypot(2.0, 2.0) - 0.5, abs=1e-12)
    assert _ray(2.0, 0.1, 0.3, rects=[(2.0, 0.0, 1.0, 1.0, 0.0)]) == 0.0      # inside
    assert _ray(1.5, 0.0, math.pi, rects=[(2.0, 0.0, 1.0, 1.0, 0.0)]) == 0.0  # on the left face, looking away
    assert _ray(0.0, 0.0, 0.0, rects=[(2.0, 0.7, 1.0, 1.0, 0.0)]) == 4.0      # beside the slab: a miss
