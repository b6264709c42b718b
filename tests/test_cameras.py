"""Cameras as a person holds them: `camera.hold: ycbv` draws the distance and elevation of
the real YCB-Video clips (the default with `camera_model: ycbv`); `uniform` is as before."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.scene import config as C
from datagen.scene.cameras import draw_elevation_distance, sample_camera
from datagen.scene.config import RenderConfig


def test_the_ycbv_camera_is_held_as_in_the_real_clips_by_default():
    cfg = RenderConfig(camera_model="ycbv")
    assert cfg.camera.hold == "ycbv"
    assert cfg.camera.distance == C.YCBV_DISTANCE_RANGE
    assert cfg.camera.pitch_deg == C.YCBV_ELEVATION_RANGE
    assert cfg.object_share is None  # the distance as drawn, not set by the pixel share
    again = RenderConfig.model_validate(cfg.model_dump(mode="json"))  # a worker's copy
    assert again == cfg
    given = RenderConfig(camera_model="ycbv", object_share=(0.1, 0.3),
                         camera={"distance": (0.5, 1.2)})
    assert given.object_share == (0.1, 0.3) and given.camera.distance == (0.5, 1.2)
    assert given.camera.pitch_deg == C.YCBV_ELEVATION_RANGE
    other = RenderConfig(camera_model="realsense")
    assert other.camera.hold == "uniform" and other.camera.distance == (0.55, 0.9)
    assert other.object_share == (0.1, 0.3)
    assert RenderConfig(camera_model="ycbv", camera={"hold": "uniform"}).camera.distance == \
        (0.55, 0.9)
    # stating the default hold changes nothing; `ycbv` named for another camera holds it so
    assert RenderConfig(camera_model="ycbv", camera={"hold": "ycbv"}) == cfg
    named = RenderConfig(camera_model="realsense", camera={"hold": "ycbv"})
    assert named.camera.distance == C.YCBV_DISTANCE_RANGE and named.object_share is None
    assert RenderConfig.model_validate(named.model_dump(mode="json")) == named


def test_held_draws_follow_the_fitted_distribution():
    cam = RenderConfig(camera_model="ycbv").camera
    rng = np.random.default_rng(0)
    pitch, dist = np.array([draw_elevation_distance(cam, rng) for _ in range(4000)]).T
    assert abs(np.median(dist) / C.YCBV_DISTANCE_M - 1) < 0.03
    assert abs(np.median(pitch) - C.YCBV_ELEVATION_DEG) < 1.0
    assert abs(np.std(np.log(dist)) - C.YCBV_DISTANCE_LOG_SIGMA) < 0.03
    assert abs(np.std(pitch) - C.YCBV_ELEVATION_SIGMA_DEG) < 1.0
    lo, hi = cam.distance
    assert lo <= dist.min() and dist.max() <= hi
    narrow = cam.model_copy(update={"distance": (0.8, 1.0), "pitch_deg": (40.0, 45.0)})
    p2, d2 = np.array([draw_elevation_distance(narrow, rng) for _ in range(500)]).T
    assert 0.8 <= d2.min() and d2.max() <= 1.0 and 40 <= p2.min() and p2.max() <= 45


@pytest.mark.parametrize("hold", ["uniform", "ycbv"])
def test_a_view_takes_as_many_numbers_from_its_stream_either_way(hold):
    """Both holds draw one number each for pitch and distance: what follows in the stream
    (roll, look-at jitter) is the same; a uniform view is the one of earlier versions."""
    cam = RenderConfig(camera_model="ycbv", camera={"hold": hold}).camera
    T, info = sample_camera(cam, np.zeros(3), np.random.default_rng(3))
    ref = np.random.default_rng(3)
    yaw = ref.uniform(*cam.yaw_deg)
    pitch, dist = ref.uniform(*cam.pitch_deg), ref.uniform(*cam.distance)
    roll = ref.uniform(-cam.roll_jitter_deg, cam.roll_jitter_deg)
    assert info["yaw_deg"] == yaw and info["roll_deg"] == roll
    if hold == "uniform":
        assert (info["pitch_deg"], info["distance_m"]) == (pitch, dist)
    eye = T[:3, 3]
    assert abs(np.degrees(np.arcsin(eye[2] / np.linalg.norm(eye))) - info["pitch_deg"]) < 4
