"""Physically generated (2D skeleton, depth) pairs for the depth estimators f_n, f_l, f_r.

The paper (§5.1.3, §5.2.2) trains its three depth regressors on OpenSign, Kinect V2
RGB-D recordings that are not public. This module replaces them with a small physical
model: a 3D upper body with sampled anthropometry, joint angles and torso orientation,
placed 1.0-4.5 m in front of a Kinect-V2-like pinhole camera and projected into the
1080-row reference frame, with pixel noise and occasional missing joints. The ground
truth is exact: the depth (camera ``Z``, as a Kinect depth map reports it) of the Neck
and of each hand centre.

Coordinates:
    * *Body frame* (metres, origin at the Neck, before the torso rotation): ``x`` toward
      the person's left (image right when the person faces the camera), ``y`` down,
      ``z`` away from the camera, so the person's forward is ``-z``.
    * *Camera frame* (metres): ``X`` right, ``Y`` down, ``Z`` along the optical axis.
      Projection ``u = fx X / Z + cx``, ``v = fy Y / Z + cy``.
    * 3D joint arrays ``(..., 8, 3)`` are in **OpenPose index order 0-7** (Nose, Neck,
      RShoulder, RElbow, RWrist, LShoulder, LElbow, LWrist), so that
      ``body[:, :8]`` of the projected BODY_25 array matches them one to one.
    * The hand centre of each side is the wrist moved along the hand direction by the
      hand offset (the hand direction is the forearm direction tilted by a small wrist
      deviation); its ``Z`` is the hand depth.

Sampled ranges (uniform unless stated; all sampled independently per pose, in this order,
from one ``numpy.random.default_rng(seed)`` so results are deterministic given ``seed``):

=======================  =====================  ==============================================
quantity                 range                  source / reasoning
=======================  =====================  ==============================================
shoulder half-width      0.155-0.215 m          half the biacromial breadth, ANSUR II
(Neck -> shoulder kp)                           (Gordon et al. 2014): 5th pct. women
                                                ~ 335 mm, 95th pct. men ~ 445 mm, less
                                                ~ 1.5 cm from the acromion tip to the
                                                shoulder joint centre OpenPose marks
upper arm                0.280-0.370 m          acromion-radiale length, ANSUR II 5th pct.
(shoulder -> elbow)                             women ~ 285 mm, 95th pct. men ~ 365 mm
forearm                  0.220-0.295 m          radiale-stylion length, ANSUR II 5th pct.
(elbow -> wrist)                                women ~ 225 mm, 95th pct. men ~ 290 mm
hand offset              0.070-0.100 m          ~ 0.45 x hand length (ANSUR II / NASA-STD-
(wrist -> hand centre)                          3000 Vol. I §3: 5th pct. women ~ 165 mm,
                                                95th pct. men ~ 205 mm); the mean of the
                                                21 hand keypoints lies near the knuckles
Neck -> Nose, up         0.160-0.220 m          stature - acromial height (~ 0.29-0.32 m,
                                                ANSUR II) minus vertex-to-nose-tip
                                                (~ 0.11-0.13 m)
Neck -> Nose, forward    0.060-0.110 m          nose tip in front of the shoulder plane
shoulder drop / shrug    -0.01-0.04 m (down),   shoulder keypoints sit slightly below the
                         +/-0.03 m (fwd)        OpenPose Neck
head yaw, pitch          +/-40 deg, +/-20 deg   relative to the torso
arm elevation            0-175 deg              0 = hanging, 90 = horizontal, 180 = up
arm azimuth              -30-135 deg            0 = sideways in the frontal plane,
                         (across: 90-150)       90 = forward, 135 = across the body
elbow flexion            0-150 deg              full extension to full flexion
elbow bend plane         +/-90 deg              around the upper arm, from "forward-up"
wrist deviation          0-35 deg               hand direction vs forearm
torso yaw, pitch, roll   +/-50, -15..20, +/-10  deg, about the Neck
neck depth ``Z``         1.0-4.5 m              the Kinect V2 depth sensor works up to
                                                ~4.5 m (docs/architecture.md
                                                #generated-depth-pairs)
neck image position      u 30-70 % of width,    where a person framed by the camera is
                         v 25-60 % of height
pixel noise              sigma 0.5-3.0 px       per pose, in the 1080-row frame
missing joints           3 % per joint +        confidence 0 and coordinates 0 (as
                         outside the image      OpenPose writes them)
=======================  =====================  ==============================================

Segment lengths are drawn from a normal distribution whose 5th and 95th percentiles are
the range ends above (clipped at +/-2.5 sd), with a shared body-size factor (loading
0.7, so any two segments correlate at 0.49), because tall people have long arms *and*
wide shoulders: this keeps the scale ambiguity (a small person near looks like a big
person far) as hard as it is in reality. Each arm independently follows one of four
gesture modes: *rest* (20 %: hanging, little flexion), *face / chest* (20 %: upper arm
forward, elbow strongly flexed, hand near the face or chest), *across* (10 %: upper arm
forward and inward, 90-150 deg azimuth, the hand reaching the other side of the body)
and *free* (50 %: the full ranges above: raised, sideways, forward, across). Arm poses
that put the elbow, wrist or hand inside the torso box or the head sphere are re-drawn.

The anthropometric numbers are rounded values of the published percentile tables
(ANSUR II: C. C. Gordon et al., *2012 Anthropometric Survey of U.S. Army Personnel:
Methods and Summary Statistics*, NATICK/TR-15/007, 2014; NASA-STD-3000 *Man-Systems
Integration Standards* Vol. I §3 "Anthropometry and Biomechanics", 1995), quoted to
about 5 mm and widened by a few millimetres; they are priors for a generator, not
measurements; check the tables themselves before citing a specific value.

Camera: :data:`KINECT_V2` is a 1920 x 1080 pinhole with ``fx = fy = 1060`` px and the
principal point at the image centre, close to published Kinect V2 colour-camera
calibrations (1050-1080 px).

Reference:
    Mazhar, Ramdani, Cherubini, *A Deep Learning Framework for Recognizing both Static
    and Dynamic Gestures*, Sensors 21(6), 2021, §5.1.3 and §5.2.2.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from stadnet_keras.pose.keypoints import (
    L_ELBOW,
    L_SHOULDER,
    L_WRIST,
    NECK,
    NOSE,
    NUM_BODY_JOINTS,
    NUM_HAND_JOINTS,
    R_ELBOW,
    R_SHOULDER,
    R_WRIST,
)

REFERENCE_HEIGHT = 1080.0


# --------------------------------------------------------------------------- camera
@dataclasses.dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera without distortion.

    Args:
        width: image width in pixels.
        height: image height in pixels.
        fx: focal length along ``u`` in pixels.
        fy: focal length along ``v`` in pixels.
        cx: principal point ``u`` (``None``: ``width / 2``).
        cy: principal point ``v`` (``None``: ``height / 2``).
    """

    width: int = 1920
    height: int = 1080
    fx: float = 1060.0
    fy: float = 1060.0
    cx: float | None = None
    cy: float | None = None

    @property
    def principal_point(self) -> tuple[float, float]:
        cx = self.width / 2.0 if self.cx is None else float(self.cx)
        cy = self.height / 2.0 if self.cy is None else float(self.cy)
        return cx, cy

    def project(self, points: np.ndarray) -> np.ndarray:
        """Camera-frame points ``(..., 3)`` metres -> pixels ``(..., 2)`` in this camera's image."""
        points = np.asarray(points, dtype=np.float64)
        cx, cy = self.principal_point
        z = points[..., 2]
        safe_z = np.where(np.abs(z) > 1e-9, z, 1e-9)
        u = self.fx * points[..., 0] / safe_z + cx
        v = self.fy * points[..., 1] / safe_z + cy
        return np.stack([u, v], axis=-1)

    def back_project(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Pixels ``(..., 2)`` at depth ``Z`` ``(...)`` -> camera-frame points ``(..., 3)``."""
        pixels = np.asarray(pixels, dtype=np.float64)
        depth = np.asarray(depth, dtype=np.float64)
        cx, cy = self.principal_point
        x = (pixels[..., 0] - cx) * depth / self.fx
        y = (pixels[..., 1] - cy) * depth / self.fy
        return np.stack([x, y, depth], axis=-1)


#: Kinect-V2-like colour camera (the OpenSign sensor of the paper).
KINECT_V2 = PinholeCamera(width=1920, height=1080, fx=1060.0, fy=1060.0)


# --------------------------------------------------------------------------- anthropometry
@dataclasses.dataclass(frozen=True)
class Anthropometry:
    """Segment lengths of one person, metres (see the module docstring for the sources).

    Example:
    >>> Anthropometry().upper_arm
    0.325
    """

    shoulder_half_width: float = 0.185
    upper_arm: float = 0.325
    forearm: float = 0.258
    hand_offset: float = 0.085
    nose_up: float = 0.19
    nose_forward: float = 0.085


#: (low, high) = (5th, 95th) percentile ranges used by the generator, metres.
ANTHROPOMETRY_RANGES = {
    "shoulder_half_width": (0.155, 0.215),
    "upper_arm": (0.280, 0.370),
    "forearm": (0.220, 0.295),
    "hand_offset": (0.070, 0.100),
    "nose_up": (0.160, 0.220),
    "nose_forward": (0.060, 0.110),
}

#: Arm gesture modes: (probability, elevation, azimuth, flexion, bend plane) in degrees.
ARM_MODES = (
    ("rest", 0.2, (0.0, 25.0), (-20.0, 60.0), (0.0, 45.0), (-45.0, 45.0)),
    ("face", 0.2, (15.0, 70.0), (50.0, 120.0), (100.0, 150.0), (-60.0, 60.0)),
    ("across", 0.1, (40.0, 110.0), (90.0, 150.0), (20.0, 120.0), (-60.0, 60.0)),
    ("free", 0.5, (0.0, 175.0), (-30.0, 135.0), (0.0, 150.0), (-90.0, 90.0)),
)


# --------------------------------------------------------------------------- geometry helpers
def _normalise(vectors: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors / np.maximum(norm, 1e-12)


def rotation_matrix(yaw, pitch, roll) -> np.ndarray:
    """Rotations ``R = R_y(yaw) R_x(pitch) R_z(roll)`` (radians, broadcast) -> ``(..., 3, 3)``.

    ``yaw`` turns about the vertical (``y``) axis, ``pitch`` leans forward / backward
    about ``x`` (positive: the head comes toward the camera), ``roll`` tilts sideways
    about ``z``.
    """
    yaw, pitch, roll = np.broadcast_arrays(
        np.asarray(yaw, np.float64), np.asarray(pitch, np.float64), np.asarray(roll, np.float64)
    )
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    one, zero = np.ones_like(yaw), np.zeros_like(yaw)
    r_yaw = np.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).reshape(yaw.shape + (3, 3))
    # positive pitch: a point above the neck (y < 0) moves toward the camera (z < 0)
    r_pitch = np.stack([one, zero, zero, zero, cp, sp, zero, -sp, cp], -1).reshape(yaw.shape + (3, 3))
    r_roll = np.stack([cr, -sr, zero, sr, cr, zero, zero, zero, one], -1).reshape(yaw.shape + (3, 3))
    return r_yaw @ r_pitch @ r_roll


def _arm_directions(side_sign, elevation, azimuth, flexion, bend_plane):
    """Upper-arm and forearm unit vectors in the body frame (angles in radians).

    ``side_sign`` is -1 for the right arm (outward = -x) and +1 for the left arm.
    """
    sin_e = np.sin(elevation)
    upper = np.stack(
        [side_sign * sin_e * np.cos(azimuth), np.cos(elevation), -sin_e * np.sin(azimuth)], axis=-1
    )
    # bend reference: the component of "forward and up" perpendicular to the upper arm
    reference = np.broadcast_to(np.array([0.0, -0.5, -1.0]), upper.shape)
    ortho = reference - np.sum(reference * upper, -1, keepdims=True) * upper
    fallback = np.broadcast_to(np.array([0.0, -1.0, 0.0]), upper.shape)
    fallback = fallback - np.sum(fallback * upper, -1, keepdims=True) * upper
    small = np.linalg.norm(ortho, axis=-1, keepdims=True) < 1e-3
    ortho = _normalise(np.where(small, fallback, ortho))
    binormal = np.cross(upper, ortho)
    bend = ortho * np.cos(bend_plane)[..., None] + side_sign * binormal * np.sin(bend_plane)[..., None]
    forearm = upper * np.cos(flexion)[..., None] + bend * np.sin(flexion)[..., None]
    return upper, _normalise(forearm)


def _tilt(direction, rng_normal, angle):
    """``direction`` tilted by ``angle`` (radians) toward a random perpendicular."""
    perpendicular = rng_normal - np.sum(rng_normal * direction, -1, keepdims=True) * direction
    perpendicular = _normalise(perpendicular)
    return _normalise(direction * np.cos(angle)[..., None] + perpendicular * np.sin(angle)[..., None])


def build_pose(
    anthropometry: Anthropometry | None = None,
    right_arm=(10.0, 20.0, 20.0, 0.0),
    left_arm=(10.0, 20.0, 20.0, 0.0),
    torso=(0.0, 0.0, 0.0),
    head=(0.0, 0.0),
    shoulder_offset=(0.02, 0.0),
    wrist_deviation=0.0,
) -> dict[str, np.ndarray]:
    """One fixed 3D upper-body pose, Neck at the origin, in the (rotated) body frame.

    Args:
        anthropometry: segment lengths (default: a median adult, :class:`Anthropometry`).
        right_arm: ``(elevation, azimuth, flexion, bend_plane)`` in degrees (see the
            module docstring; ``(0, 0, 0, 0)`` is a straight arm hanging down).
        left_arm: the same for the left arm (mirror-symmetric convention).
        torso: ``(yaw, pitch, roll)`` in degrees, about the Neck.
        head: ``(yaw, pitch)`` of the head relative to the torso, degrees.
        shoulder_offset: ``(down, forward)`` of the shoulder keypoints from the Neck, m.
        wrist_deviation: angle of the hand direction from the forearm, degrees (tilted
            toward the body-frame ``-z``, i.e. forward, or ``-y`` if parallel).

    Returns:
        dict with ``points`` ``(8, 3)`` (OpenPose order 0-7, metres, Neck = 0),
        ``left_hand`` and ``right_hand`` ``(3,)`` hand centres.

    Example:
    >>> pose = build_pose()
    >>> camera_points = place_pose(pose["points"], distance=2.0)
    >>> bool(abs(camera_points[1, 2] - 2.0) < 1e-9)
    True
    """
    a = anthropometry or Anthropometry()
    rotation = rotation_matrix(*np.radians(torso))
    points = np.zeros((8, 3))
    head_rotation = rotation_matrix(np.radians(head[0]), np.radians(head[1]), 0.0)
    points[NOSE] = head_rotation @ np.array([0.0, -a.nose_up, -a.nose_forward])
    down, forward = shoulder_offset
    points[R_SHOULDER] = [-a.shoulder_half_width, down, -forward]
    points[L_SHOULDER] = [a.shoulder_half_width, down, -forward]
    hands = {}
    for side_sign, arm, (shoulder, elbow, wrist), name in (
        (-1.0, right_arm, (R_SHOULDER, R_ELBOW, R_WRIST), "right_hand"),
        (1.0, left_arm, (L_SHOULDER, L_ELBOW, L_WRIST), "left_hand"),
    ):
        upper, fore = _arm_directions(side_sign, *np.radians(np.asarray(arm, np.float64)))
        points[elbow] = points[shoulder] + a.upper_arm * upper
        points[wrist] = points[elbow] + a.forearm * fore
        toward = np.array([0.0, 0.0, -1.0]) if abs(fore[2]) < 0.99 else np.array([0.0, -1.0, 0.0])
        hand_direction = _tilt(fore, toward, np.radians(np.asarray(wrist_deviation, np.float64)))
        hands[name] = points[wrist] + a.hand_offset * hand_direction
    return {
        "points": points @ rotation.T,
        "left_hand": rotation @ hands["left_hand"],
        "right_hand": rotation @ hands["right_hand"],
    }


def place_pose(points_body, distance, neck_pixel=None, camera: PinholeCamera = KINECT_V2) -> np.ndarray:
    """Put a Neck-centred pose at Neck depth ``distance`` (m), the Neck seen at ``neck_pixel``.

    Args:
        points_body: ``(..., K, 3)`` body-frame points (the Neck at the origin), e.g.
            ``build_pose()["points"]``; hand centres can be passed too (``(..., 3)`` with
            ``K`` omitted is not accepted: stack them as ``(..., 1, 3)``).
        distance: Neck depth ``Z`` in metres, scalar or ``(...)``.
        neck_pixel: ``(u, v)`` of the Neck in the camera image (default: principal point).
        camera: the camera.

    Returns:
        ``(..., K, 3)`` camera-frame points in metres. The body is translated, not
        rotated, so the same pose placed farther away looks the same, only smaller.
    """
    points_body = np.asarray(points_body, np.float64)
    distance = np.asarray(distance, np.float64)
    if neck_pixel is None:
        neck_pixel = camera.principal_point
    neck = camera.back_project(np.asarray(neck_pixel, np.float64), distance)
    return points_body + neck[..., None, :]


def project_upper_body(
    points_3d,
    camera: PinholeCamera = KINECT_V2,
    noise_px=0.0,
    missing_prob: float = 0.0,
    confidence=1.0,
    seed=None,
    reference_height: float = REFERENCE_HEIGHT,
) -> np.ndarray:
    """Camera-frame upper-body joints -> BODY_25 keypoints in the 1080-row reference frame.

    Args:
        points_3d: ``(n, 8, 3)`` camera-frame joints in metres, OpenPose order 0-7.
        camera: the camera that sees them.
        noise_px: standard deviation of the Gaussian pixel noise (reference-frame pixels),
            scalar or ``(n,)``.
        missing_prob: probability that each joint is dropped (confidence and
            coordinates 0). Joints outside the image or behind the camera are always
            missing.
        confidence: confidence written for present joints, scalar or ``(n, 8)``.
        seed: seed or ``numpy.random.Generator`` for noise and drops (``None``: no
            randomness is allowed, so ``noise_px`` and ``missing_prob`` must be 0).
        reference_height: rows of the reference frame; pixels are scaled by
            ``reference_height / camera.height``.

    Returns:
        ``(n, 25, 3)`` float32 ``(x, y, confidence)``; joints 8-24 are missing.
    """
    points_3d = np.asarray(points_3d, np.float64)
    if points_3d.ndim != 3 or points_3d.shape[1:] != (8, 3):
        raise ValueError(
            f"project_upper_body: `points_3d` must have shape (n, 8, 3) metres, OpenPose order 0-7. "
            f"Received: shape {points_3d.shape}"
        )
    n = points_3d.shape[0]
    pixels = camera.project(points_3d)
    inside = (
        (points_3d[..., 2] > 0.05)
        & (pixels[..., 0] >= 0) & (pixels[..., 0] < camera.width)
        & (pixels[..., 1] >= 0) & (pixels[..., 1] < camera.height)
    )
    scale = reference_height / camera.height
    pixels = pixels * scale
    noise = np.asarray(noise_px, np.float64)
    needs_random = bool(np.any(noise > 0)) or missing_prob > 0
    if needs_random:
        if seed is None:
            raise ValueError(
                "project_upper_body: pass `seed` when `noise_px` or `missing_prob` is non-zero. "
                f"Received: seed=None, noise_px={noise_px}, missing_prob={missing_prob}"
            )
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        sigma = np.broadcast_to(noise, (n,))[:, None, None]
        pixels = pixels + rng.normal(size=pixels.shape) * sigma
        dropped = rng.random((n, 8)) < missing_prob
        inside &= ~dropped
    body = np.zeros((n, NUM_BODY_JOINTS, 3), np.float32)
    body[:, :8, :2] = pixels
    body[:, :8, 2] = np.broadcast_to(np.asarray(confidence, np.float64), (n, 8))
    body[:, :8][~inside] = 0.0
    return body


def project_points(points_3d, camera: PinholeCamera = KINECT_V2, reference_height: float = REFERENCE_HEIGHT):
    """Any camera-frame points ``(..., 3)`` -> ``(..., 3)`` reference-frame ``(x, y, visible)``."""
    points_3d = np.asarray(points_3d, np.float64)
    pixels = camera.project(points_3d)
    visible = (
        (points_3d[..., 2] > 0.05)
        & (pixels[..., 0] >= 0) & (pixels[..., 0] < camera.width)
        & (pixels[..., 1] >= 0) & (pixels[..., 1] < camera.height)
    )
    out = np.concatenate([pixels * (reference_height / camera.height), visible[..., None]], axis=-1)
    out[~visible] = 0.0
    return out.astype(np.float32)


# --------------------------------------------------------------------------- sampling
def _uniform(rng, low_high, size):
    low, high = low_high
    return rng.uniform(low, high, size)


def sample_anthropometry(n: int, seed=0, correlation: float = 0.7) -> dict[str, np.ndarray]:
    """``n`` correlated sets of segment lengths, metres (``ANTHROPOMETRY_RANGES`` are 5th-95th pct.).

    ``correlation`` is each segment's loading on a shared body-size factor (two segments
    then correlate at ``correlation ** 2``).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    size_factor = rng.standard_normal(n)
    out = {}
    for name, (low, high) in ANTHROPOMETRY_RANGES.items():
        z = correlation * size_factor + np.sqrt(1.0 - correlation**2) * rng.standard_normal(n)
        z = np.clip(z, -2.5, 2.5)
        mean, sd = (low + high) / 2.0, (high - low) / (2.0 * 1.6449)
        out[name] = mean + sd * z
    return out


def _sample_arm_angles(rng, n):
    """``(n, 4)`` radians (elevation, azimuth, flexion, bend plane) drawn from :data:`ARM_MODES`."""
    probabilities = np.array([mode[1] for mode in ARM_MODES])
    choice = rng.choice(len(ARM_MODES), size=n, p=probabilities / probabilities.sum())
    angles = np.zeros((n, 4))
    draws = rng.random((n, 4))
    for index, mode in enumerate(ARM_MODES):
        selected = choice == index
        for column, (low, high) in enumerate(mode[2:]):
            angles[selected, column] = low + (high - low) * draws[selected, column]
    return np.radians(angles)


def _collides(points, shoulder_half_width, nose):
    """Points ``(n, 3)`` (body frame, before torso rotation) inside the torso box or the head."""
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    torso = (np.abs(x) < 0.85 * shoulder_half_width) & (y > 0.03) & (y < 0.60) & (z > -0.10) & (z < 0.12)
    head_centre = nose + np.array([0.0, -0.01, 0.07])
    head = np.linalg.norm(points - head_centre, axis=-1) < 0.085
    return torso | head


def _hand_keypoints(wrist, centre, hand_direction, palm_normal_hint, hand_length):
    """A coarse 21-point open hand (OpenPose order) whose 3D mean is ``centre`` exactly."""
    n = wrist.shape[0]
    across = np.cross(hand_direction, palm_normal_hint)
    across = _normalise(np.where(np.linalg.norm(across, axis=-1, keepdims=True) < 1e-6,
                                 np.cross(hand_direction, [1.0, 0.0, 0.0]), across))
    length = hand_length[:, None, None]
    # finger k (thumb .. little): lateral offset and splay; 4 joints along each finger
    lateral = np.array([0.45, 0.2, 0.0, -0.18, -0.34])
    splay = np.array([0.9, 0.15, 0.0, -0.12, -0.25])
    along = np.array([0.25, 0.45, 0.6, 0.72])
    keypoints = np.zeros((n, NUM_HAND_JOINTS, 3))
    keypoints[:, 0] = wrist
    for finger in range(5):
        direction = _normalise(hand_direction + splay[finger] * across)
        base = wrist + (0.2 * hand_length)[:, None] * hand_direction + (
            lateral[finger] * 0.35 * hand_length
        )[:, None] * across
        for joint in range(4):
            keypoints[:, 1 + 4 * finger + joint] = base + (along[joint] * length[:, 0]) * direction
    keypoints += (centre - keypoints.mean(axis=1))[:, None, :]
    return keypoints


def generate_depth_pairs(
    n: int,
    seed: int = 0,
    camera: PinholeCamera = KINECT_V2,
    distance_range=(1.0, 4.5),
    noise_px=(0.5, 3.0),
    missing_prob: float = 0.03,
    hand_keypoints: bool = False,
    reference_height: float = REFERENCE_HEIGHT,
) -> dict[str, np.ndarray]:
    """``n`` physically generated (2D skeleton, depth) pairs; deterministic given ``seed``.

    Args:
        n: number of poses.
        seed: random seed (every draw comes from ``numpy.random.default_rng(seed)``).
        camera: the camera (default :data:`KINECT_V2`).
        distance_range: Neck depth range ``(low, high)`` in metres, sampled uniformly.
        noise_px: ``(low, high)`` of the per-pose pixel-noise sigma (reference-frame
            pixels), or a scalar.
        missing_prob: per-joint drop probability (on top of joints outside the image).
        hand_keypoints: also return coarse 21-point hands ``hand_left``/``hand_right``
            ``(n, 21, 3)`` (projected, missing outside the image).
        reference_height: rows of the reference frame.

    Returns:
        dict of arrays: ``body`` ``(n, 25, 3)`` float32 reference-frame pixels with
        confidence (joints 8-24 missing); ``neck_depth``, ``left_hand_depth``,
        ``right_hand_depth`` ``(n,)`` float32 metres (camera ``Z``); ``points_3d``
        ``(n, 8, 3)`` camera-frame metres (OpenPose order 0-7, before noise);
        ``left_hand_3d``, ``right_hand_3d`` ``(n, 3)`` hand centres; ``left_hand_2d``,
        ``right_hand_2d`` ``(n, 3)`` projected hand centres ``(x, y, visible)``; and
        the sampled parameters ``shoulder_half_width``, ``upper_arm``, ``forearm``,
        ``hand_offset``, ``torso_angles`` ``(n, 3)`` radians, ``noise_px`` ``(n,)``.

    Example:
    >>> pairs = generate_depth_pairs(4, seed=1)
    >>> pairs["body"].shape, pairs["neck_depth"].shape
    ((4, 25, 3), (4,))
    """
    if int(n) < 0:
        raise ValueError(f"generate_depth_pairs: `n` must be >= 0. Received: n={n}")
    n = int(n)
    low, high = float(distance_range[0]), float(distance_range[1])
    if not 0.1 < low <= high:
        raise ValueError(
            f"generate_depth_pairs: `distance_range` must be 0.1 < low <= high metres. Received: {distance_range}"
        )
    rng = np.random.default_rng(seed)
    sizes = sample_anthropometry(n, rng)
    s = sizes["shoulder_half_width"]

    # head and shoulders, body frame before the torso rotation
    points = np.zeros((n, 8, 3))
    head_yaw = rng.uniform(-40.0, 40.0, n)
    head_pitch = rng.uniform(-20.0, 20.0, n)
    head_rotation = rotation_matrix(np.radians(head_yaw), np.radians(head_pitch), 0.0)
    nose_local = np.stack([np.zeros(n), -sizes["nose_up"], -sizes["nose_forward"]], -1)
    points[:, NOSE] = np.einsum("nij,nj->ni", head_rotation, nose_local)
    drop = rng.uniform(-0.01, 0.04, (n, 2))
    forward = rng.uniform(-0.03, 0.03, (n, 2))
    points[:, R_SHOULDER] = np.stack([-s, drop[:, 0], -forward[:, 0]], -1)
    points[:, L_SHOULDER] = np.stack([s, drop[:, 1], -forward[:, 1]], -1)

    hands, hand_dirs = {}, {}
    for side_sign, (shoulder, elbow, wrist), name in (
        (-1.0, (R_SHOULDER, R_ELBOW, R_WRIST), "right"),
        (1.0, (L_SHOULDER, L_ELBOW, L_WRIST), "left"),
    ):
        angles = _sample_arm_angles(rng, n)
        deviation = np.radians(rng.uniform(0.0, 35.0, n))
        tilt_noise = rng.standard_normal((n, 3))
        pending = np.ones(n, bool)
        elbow_p = np.zeros((n, 3))
        wrist_p = np.zeros((n, 3))
        hand_p = np.zeros((n, 3))
        hand_d = np.zeros((n, 3))
        for attempt in range(20):
            index = np.flatnonzero(pending)
            if index.size == 0:
                break
            if attempt > 0:  # re-draw colliding arms (from the same generator: deterministic)
                angles[index] = _sample_arm_angles(rng, index.size)
            upper, fore = _arm_directions(side_sign, *angles[index].T)
            elbow_p[index] = points[index, shoulder] + sizes["upper_arm"][index, None] * upper
            wrist_p[index] = elbow_p[index] + sizes["forearm"][index, None] * fore
            hand_d[index] = _tilt(fore, tilt_noise[index], deviation[index])
            hand_p[index] = wrist_p[index] + sizes["hand_offset"][index, None] * hand_d[index]
            collide = np.zeros(index.size, bool)
            for candidate in (elbow_p[index], wrist_p[index], hand_p[index]):
                collide |= _collides(candidate, s[index], points[index, NOSE])
            pending[index[~collide]] = False
        points[:, elbow] = elbow_p
        points[:, wrist] = wrist_p
        hands[name] = hand_p
        hand_dirs[name] = hand_d

    torso_angles = np.radians(
        np.stack([rng.uniform(-50.0, 50.0, n), rng.uniform(-15.0, 20.0, n), rng.uniform(-10.0, 10.0, n)], -1)
    )
    rotation = rotation_matrix(*torso_angles.T)
    depth = rng.uniform(low, high, n)
    neck_pixel = np.stack(
        [rng.uniform(0.3, 0.7, n) * camera.width, rng.uniform(0.25, 0.6, n) * camera.height], -1
    )
    neck = camera.back_project(neck_pixel, depth)

    def to_camera(body_points):
        return np.einsum("nij,n...j->n...i", rotation, body_points) + (
            neck[:, None, :] if body_points.ndim == 3 else neck
        )

    points_3d = to_camera(points)
    left_3d, right_3d = to_camera(hands["left"]), to_camera(hands["right"])

    if np.ndim(noise_px) == 0:
        sigma = np.full(n, float(noise_px))
    else:
        sigma = rng.uniform(float(noise_px[0]), float(noise_px[1]), n)
    confidence = rng.uniform(0.3, 1.0, (n, 8))
    body = project_upper_body(
        points_3d, camera, noise_px=sigma, missing_prob=missing_prob, confidence=confidence,
        seed=rng, reference_height=reference_height,
    )
    out = {
        "body": body,
        "neck_depth": points_3d[:, NECK, 2].astype(np.float32),
        "left_hand_depth": left_3d[:, 2].astype(np.float32),
        "right_hand_depth": right_3d[:, 2].astype(np.float32),
        "points_3d": points_3d.astype(np.float32),
        "left_hand_3d": left_3d.astype(np.float32),
        "right_hand_3d": right_3d.astype(np.float32),
        "left_hand_2d": project_points(left_3d, camera, reference_height),
        "right_hand_2d": project_points(right_3d, camera, reference_height),
        "torso_angles": torso_angles.astype(np.float32),
        "noise_px": sigma.astype(np.float32),
    }
    for name in ("shoulder_half_width", "upper_arm", "forearm", "hand_offset"):
        out[name] = sizes[name].astype(np.float32)
    if hand_keypoints:
        hand_length = sizes["hand_offset"] / 0.45
        for name, wrist in (("left", L_WRIST), ("right", R_WRIST)):
            hint = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (n, 3))
            keypoints_body = _hand_keypoints(points[:, wrist], hands[name], hand_dirs[name], hint, hand_length)
            keypoints_3d = to_camera(keypoints_body)
            projected = project_points(keypoints_3d, camera, reference_height)
            visible = projected[..., 2] > 0
            projected[..., :2] += (rng.normal(size=projected[..., :2].shape) * sigma[:, None, None]).astype(np.float32)
            projected[..., 2] = np.where(visible, 0.8, 0.0)
            projected[~visible] = 0.0
            out[f"hand_{name}"] = projected.astype(np.float32)
    return out
