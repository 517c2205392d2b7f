"""The tracker pictures are drawn from what the commands return, over the wire."""

from __future__ import annotations

from pathlib import Path

import pytest
from PIL import Image

from catchsim_client.cli import main


@pytest.mark.slow
def test_tracker_pictures_come_from_a_served_throw(tmp_path: Path) -> None:
    """The study starts its own server (the session one may be under another client's lease)."""
    assert main(["experiment", "tracker", "--out", str(tmp_path)]) == 0
    for name in ("tracker_depth_frame.png", "tracker_throw.png"):
        with Image.open(tmp_path / name) as image:
            assert image.width > 300 and image.height > 300
