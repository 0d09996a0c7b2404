"""Plane fit, in-plane frame, joint angles and rigid-cluster landmarks against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from mocap_synth import synthetic_reach
from scipy.spatial.transform import Rotation

from reachlab.arm import Subject, elbow, fingertip
from reachlab.errors import MarkerMapError
from reachlab.io import MarkerData
from reachlab.io.markers import parse_marker_map, resolve_landmarks, rigid_transfer
from reachlab.planar import planar_arm


@pytest.mark.parametrize(("tilt", "yaw"), [(0.0, 0.0), (12.0, 20.0), (-25.0, 135.0)])
def test_planar_reconstruction_recovers_angles_and_tilt(tilt, yaw):
    reach = synthetic_reach(tilt_deg=tilt, yaw_deg=yaw, shoulder_drift=(0.05, -0.02))
    arm = planar_arm(reach["shoulder"], reach["elbow"], reach["finger"], up="z")
    np.testing.assert_allclose(arm.theta, reach["theta"], atol=1e-9)
    np.testing.assert_allclose(arm.hand, reach["hand2d"], atol=1e-12)
    assert arm.plane.tilt_deg == pytest.approx(abs(tilt), abs=1e-6)
    # the shoulder drifts out of the arm's plane only by translation within it: still planar
    assert arm.plane.variance_explained == pytest.approx(1.0, abs=1e-9)
    # the angles put through the arm model's own kinematics give back the markers
    subject = Subject.from_anthropometry(
        70.0, 1.75, upper_arm_length=reach["l1"], forearm_hand_length=reach["l2"]
    )
    hx, hy = fingertip(subject.params(), arm.theta[:, 0], arm.theta[:, 1])
    ex, ey = elbow(subject.params(), arm.theta[:, 0])
    np.testing.assert_allclose(np.column_stack([hx, hy]), arm.hand, atol=1e-9)
    np.testing.assert_allclose(np.column_stack([ex, ey]), arm.elbow, atol=1e-9)
    np.testing.assert_allclose(arm.upper_arm, reach["l1"], atol=1e-12)


def test_frame_signs_follow_the_lab_vertical_not_the_pca_signs():
    reach = synthetic_reach(tilt_deg=5.0)
    flip = np.diag([1.0, 1.0, -1.0])  # the same movement in a lab whose z points down
    arm = planar_arm(reach["shoulder"] @ flip, reach["elbow"] @ flip, reach["finger"] @ flip, "-z")
    np.testing.assert_allclose(arm.theta, reach["theta"], atol=1e-9)
    # a movement backwards in the lab still has x towards the fingertip
    back = np.diag([-1.0, -1.0, 1.0])
    arm = planar_arm(reach["shoulder"] @ back, reach["elbow"] @ back, reach["finger"] @ back)
    assert (arm.hand[:, 0] > 0).mean() > 0.5
    np.testing.assert_allclose(arm.theta, reach["theta"], atol=1e-9)


@pytest.mark.parametrize("mirror", [False, True])
def test_horizontal_plane_movement(mirror):
    """Text S2's horizontal variant: y is lateral, chosen so that elbow flexion is positive;
    θ1 is then measured from the mean reach direction (a constant offset)."""
    reach = synthetic_reach(tilt_deg=90.0, yaw_deg=30.0)
    pts = [reach[k] for k in ("shoulder", "elbow", "finger")]
    if mirror:  # a left arm: the mirror image through the sagittal plane
        flip = np.diag([-1.0, 1.0, 1.0])
        pts = [p @ flip for p in pts]
    arm = planar_arm(*pts, up="z")
    assert arm.plane.horizontal and arm.plane.tilt_deg == pytest.approx(90.0)
    np.testing.assert_allclose(arm.theta[:, 1], reach["theta"][:, 1], atol=1e-9)
    offset = arm.theta[:, 0] - reach["theta"][:, 0]
    assert np.ptp(offset) < 1e-9
    assert arm.theta2_clipped == 0


def test_noise_out_of_plane_lowers_explained_variance():
    reach = synthetic_reach()
    rng = np.random.default_rng(0)
    noisy = {
        k: reach[k] + rng.normal(0, 0.01, reach[k].shape) for k in ("shoulder", "elbow", "finger")
    }
    arm = planar_arm(noisy["shoulder"], noisy["elbow"], noisy["finger"])
    assert 0.95 < arm.plane.variance_explained < 0.9999
    assert np.median(np.abs(arm.theta - reach["theta"])) < 0.05


def test_rigid_transfer_is_exact_for_rigid_motion_and_matches_scipy():
    rng = np.random.default_rng(3)
    cluster = rng.normal(0, 0.05, (4, 3))
    landmark = np.array([[0.02, -0.1, 0.03], [0.0, 0.05, -0.08]])
    rots = Rotation.random(50, random_state=4)
    shifts = rng.normal(0, 0.5, (50, 3))
    frames = np.stack([r.apply(cluster) + s for r, s in zip(rots, shifts, strict=True)])
    truth = np.stack([r.apply(landmark) + s for r, s in zip(rots, shifts, strict=True)])
    out, rms = rigid_transfer(cluster, landmark, frames)
    np.testing.assert_allclose(out, truth, atol=1e-12)
    assert rms < 1e-12
    frames[7, 2] = np.nan  # one cluster marker unseen: three are enough
    frames[9, :2] = np.nan  # two unseen: the frame is unknown
    out, _ = rigid_transfer(cluster, landmark, frames)
    np.testing.assert_allclose(out[7], truth[7], atol=1e-12)
    assert np.isnan(out[9]).all()
    # with noise, the SVD solution is scipy's least-squares rotation
    noisy = frames[20] + rng.normal(0, 0.002, (4, 3))
    out, rms = rigid_transfer(cluster, landmark, noisy[None])
    rot, _ = Rotation.align_vectors(noisy - noisy.mean(0), cluster - cluster.mean(0))
    expect = rot.apply(landmark - cluster.mean(0)) + noisy.mean(0)
    np.testing.assert_allclose(out[0], expect, atol=1e-10)
    assert 1e-4 < rms < 1e-2


def _data(labels, positions, name="synthetic"):
    return MarkerData(list(labels), np.asarray(positions, float), 100.0, name, "c3d")


def test_landmarks_from_a_static_trial_and_auto_detection():
    reach = synthetic_reach()
    n = len(reach["t"])
    # a 4-marker "upper-arm" cluster rigidly attached to the humerus, the elbow only in static
    th1 = reach["theta"][:, 0]
    offsets = np.array(
        [[0.10, 0.03, 0.02], [0.15, -0.03, 0.02], [0.12, 0.0, -0.04], [0.2, 0.02, 0.0]]
    )
    fwd = (reach["elbow"] - reach["shoulder"]) / reach["l1"]
    side = np.cross(fwd, np.cross(reach["finger"] - reach["shoulder"], fwd))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    normal = np.cross(fwd, side)
    cluster = np.stack(
        [reach["shoulder"] + o[0] * fwd + o[1] * side + o[2] * normal for o in offsets], axis=1
    )
    labels = ["RSHO", "RUAR1", "RUAR2", "RUAR3", "RUAR4", "RLEP", "RMEP", "RFTP"]
    trial = np.concatenate(
        [reach["shoulder"][:, None], cluster, np.full((n, 2, 3), np.nan), reach["finger"][:, None]],
        axis=1,
    )
    lep = reach["elbow"] + 0.03 * normal
    mep = reach["elbow"] - 0.03 * normal
    static = trial[:5].copy()
    static[:, 5], static[:, 6] = lep[:5], mep[:5]
    found = resolve_landmarks(_data(labels, trial), _data(labels, static))
    assert found["elbow"].method == "rigid:RUAR"
    np.testing.assert_allclose(found["elbow"].positions, reach["elbow"], atol=1e-9)
    assert np.ptp(th1) > 0.5  # the arm really rotated
    tracked = trial.copy()
    tracked[:, 5], tracked[:, 6] = lep, mep  # epicondyles tracked in the trial: used directly
    found = resolve_landmarks(_data(labels, tracked), _data(labels, static))
    assert found["elbow"].method == "midpoint"
    np.testing.assert_allclose(found["elbow"].positions, reach["elbow"], atol=1e-12)
    with pytest.raises(MarkerMapError) as info:
        resolve_landmarks(_data(labels, trial))  # no static: the elbow cannot be decided
    assert "RUAR1" in str(info.value) and "static" in str(info.value)


def test_marker_map_parsing():
    assert parse_marker_map("shoulder=RSHO, elbow=RLEP+RMEP@RUAR ,fingertip=RFTP") == {
        "shoulder": "RSHO",
        "elbow": "RLEP+RMEP@RUAR",
        "finger": "RFTP",
    }
    with pytest.raises(MarkerMapError, match="unknown role"):
        parse_marker_map("knee=RKNE")
    with pytest.raises(MarkerMapError, match="role=label"):
        parse_marker_map("RSHO")
