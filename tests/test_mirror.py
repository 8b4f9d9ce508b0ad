"""Back-view skeleton mirroring: a Kinect-style back skeleton becomes the person's true one."""
import numpy as np
from scipy.spatial.transform import Rotation

from bodycast.skeleton import INDEX
from services.segmenter.mirror import labels_facing, mirror_body
from segmenter_scenes import kinect_style_back as _kinect_view_of, tpose_body


def _truthful_back(z=2.0):
    """A person facing away: the person's left (and the Left labels) at +X, feet behind the
    ankles, bone frames with +Z (the body's front) pointing away from the camera."""
    b = tpose_body(z=z)
    p = b["position_m"].astype(np.float64).copy()
    p[:, 0] *= -1  # turn the facing-camera body around (x -> -x, z about the body's centre)
    p[:, 2] = 2 * z - p[:, 2]
    rng = np.random.default_rng(3)
    q = Rotation.from_rotvec(rng.normal(scale=0.3, size=(25, 3))).as_quat()
    for leaf in (INDEX["Head"], INDEX["FootLeft"], INDEX["FootRight"], INDEX["HandTipLeft"], INDEX["ThumbLeft"],
                 INDEX["HandTipRight"], INDEX["ThumbRight"]):
        q[leaf] = 0
    st = np.full(25, 2, np.uint8)
    st[INDEX["WristLeft"]] = 1
    return dict(b, position_m=p.astype(np.float32), orientation_xyzw=q.astype(np.float32), tracking_state=st)


def _same_rotation(a, b):
    return np.minimum(np.abs(a - b).max(1), np.abs(a + b).max(1)).max() < 1e-5


def test_mirroring_a_kinect_back_view_recovers_the_person():
    truth = _truthful_back()
    k = _kinect_view_of(truth)
    assert labels_facing(k) == "towards" and labels_facing(truth) == "away"
    m = mirror_body(k)
    assert np.allclose(m["position_m"], truth["position_m"], atol=1e-6)
    assert (m["tracking_state"] == truth["tracking_state"]).all()
    assert _same_rotation(m["orientation_xyzw"].astype(np.float64), truth["orientation_xyzw"].astype(np.float64))
    # feet point away from the camera again (toes behind the ankles)
    for a, f in (("AnkleLeft", "FootLeft"), ("AnkleRight", "FootRight")):
        assert m["position_m"][INDEX[f], 2] > m["position_m"][INDEX[a], 2]
    # the input is not modified
    assert labels_facing(k) == "towards"


def test_a_truthful_back_view_is_left_alone():
    truth = _truthful_back()
    m = mirror_body(truth)
    assert np.allclose(m["position_m"], truth["position_m"]) and np.allclose(m["orientation_xyzw"], truth["orientation_xyzw"])
    forced = mirror_body(truth, force=True)
    assert not np.allclose(forced["position_m"], truth["position_m"])


def test_bone_axes_stay_along_the_bones_after_mirroring():
    """Kinect stores at joint c the bone ending at c (+Y along parent -> c): still true after."""
    from bodycast.skeleton import PARENTS
    truth = _truthful_back()
    p = truth["position_m"].astype(np.float64)
    q = np.zeros((25, 4))
    for c in range(25):
        par = PARENTS[c]
        if par < 0 or np.linalg.norm(truth["orientation_xyzw"][c]) == 0:
            continue
        d = p[c] - p[par]
        # a frame with +Y along the bone and +Z pointing away from the camera (the body's front)
        y = d / np.linalg.norm(d)
        x = np.cross(y, [0, 0, 1.0])
        x /= np.linalg.norm(x)
        zz = np.cross(x, y)
        q[c] = Rotation.from_matrix(np.stack([x, y, zz], 1)).as_quat()
    truth = dict(truth, orientation_xyzw=q.astype(np.float32))
    m = mirror_body(_kinect_view_of(truth))
    for c in range(25):
        if np.linalg.norm(m["orientation_xyzw"][c]) == 0:
            continue
        R = Rotation.from_quat(m["orientation_xyzw"][c]).as_matrix()
        d = m["position_m"][c] - m["position_m"][PARENTS[c]]
        assert np.dot(R[:, 1], d / np.linalg.norm(d)) > 0.999
        assert R[2, 2] > 0.99  # body front away from the camera
