

def test_the_tilt_to_see_a_point_puts_it_in_the_scan_plane():
    """`tilt_to_see_rad`: the grasp scan is centred on its target (where Fine Navigation leaves a
    floor object, 61 deg below the laser: past the 0-60 deg of the preset's default sweep)."""
    import math

    import numpy as np

    from services.common.robot import RobotDescription

    rd = RobotDescription.default()
    for carriage, p in ((0.20, (0.41, 0.0, 0.0)), (0.92, (1.5, 0.3, 0.72)), (0.5, (0.6, -0.2, 0.48))):
        t = rd.tilt_to_see_rad(carriage, p)
        T = rd.laser_in_base(carriage, t)
        local = np.linalg.inv(T) @ np.array([*p, 1.0])
        assert abs(local[2]) < 1e-9 and local[0] > 0, (carriage, p, local)   # in the plane, ahead of the laser
    assert math.degrees(rd.tilt_to_see_rad(0.20, (0.41, 0.0, 0.0))) > 60.0
