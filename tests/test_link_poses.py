"""``get_link_poses``: the robot's links, the ball and the hand in one read."""

from __future__ import annotations

import numpy as np

from catchsim_client.client import Client


def test_link_poses_agree_with_the_single_reads(zclient: Client) -> None:
    zclient.reset(seed=3)
    zclient.start()
    zclient.step(n=30, positions=[0.3, -0.2, -0.8, 0.1, -0.3, 0.2])
    poses = zclient.link_poses()
    names = [link["name"] for link in poses["links"]]
    assert names[0] == "world" and "link6" in names and len(set(names)) == len(names)
    base = zclient.pose(zclient.handle("xarm6"))
    assert np.allclose(poses["links"][0]["position"], base["position"])
    ball = zclient.pose(zclient.handle("ball"))["position"]
    hand = zclient.pose(zclient.handle("hand"))["position"]
    assert poses["ball"] == ball and poses["hand"] == hand
    step = zclient.step(n=1)
    assert poses["step"] == step["step"] - 1
    moved = zclient.link_poses()
    assert np.allclose(moved["ee_position"], step["ee_position"])
    for link in moved["links"]:
        assert abs(np.linalg.norm(link["orientation"]) - 1.0) < 1e-6
