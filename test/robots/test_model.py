"""The robot model (gmd_ros.robots.model): the foot contact geometry from the URDF (no ROS)."""
from __future__ import annotations

import numpy as np
from harness import traj_urdf


def test_foot_contact_geometry_comes_from_the_urdf():
    """Every collision primitive of the foot and of the links fixed to it: G1's five 5 mm sole
    spheres (toe, side and heel) and the foot mesh's hull, in the foot link's frame."""
    from gmd_ros.robots.model import contact_geometry, floor_candidates

    g = contact_geometry(traj_urdf("g1"), "left_ankle_roll_link")
    spheres = g.points[g.radii > 0]
    expected = [[0.12, 0.03, -0.03], [0.12, -0.03, -0.03], [0.14, 0, -0.03], [-0.05, 0.025, -0.03],
                [-0.05, -0.025, -0.03]]
    assert len(spheres) == 5 and np.allclose(g.radii[g.radii > 0], 0.005)
    assert all(np.abs(spheres - e).sum(1).min() < 1e-9 for e in expected)
    assert len(g.points) > 100 and not g.skipped  # the mesh hull was read
    assert (g.points[:, 2] - g.radii).min() < -0.035  # the sphere bottoms and the mesh lie below their centres
    idx = floor_candidates(g)
    assert 3 <= len(idx) < 40  # the points that can be lowest for some foot orientation
