"""Foot clean-up (gmd_ros.motion.cleanup): grounding, contact locking with two-bone IK, planting,
path smoothing and the keyframe snap."""
import numpy as np
import pytest

from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.cleanup import (_intervals, _rolled_ankle, _toe_above_floor, clean_motion, detect_contacts, ground, leg_bone_lengths,
                                    lock_feet, plant_feet, two_bone_ik)
from gmd_ros.motion.metrics import foot_contact_shares, foot_skating_ratio, jitter

FPS = 20
FOOT = np.array([0.0, -0.07, 0.12])  # ankle -> toe base, ~0.139 m


def gait(frames=80, speed=1.0, period=1.0, stance=0.6, slide=0.0, pelvis_y=0.80, sink=0.0):
    """Procedural walk along +z built with exact bone lengths (rest-pose upper body, IK legs).

    Each ankle is planted for ``stance`` of the ``period``; with ``slide`` > 0 the planted foot
    slides forward at ``slide`` m/s about its mid-stance position (a skating model's feet).  The
    whole body is lowered by ``sink`` metres (feet under the floor)."""
    t = np.arange(frames) / FPS
    rest = sk.rest_pose()
    pelvis = np.stack([np.zeros_like(t), np.full_like(t, pelvis_y), speed * t], -1)
    j = rest[None] + pelvis[:, None]
    stride = speed * period
    for k, (hip, knee, ank, toe, phase0) in enumerate([(1, 4, 7, 10, 0.0), (2, 5, 8, 11, 0.5)]):
        ph = (t / period + phase0) % 1.0
        cyc = np.floor(t / period + phase0)
        x = rest[ank, 0]
        # mid-stance plant under the hip at ph = stance / 2
        mid_t = (cyc + stance / 2 - phase0) * period
        plant_z = speed * mid_t
        a = np.zeros((frames, 3))
        a[:, 0] = x
        a[:, 1] = 0.08
        in_st = ph < stance
        a[in_st, 2] = plant_z[in_st] + slide * (t[in_st] - mid_t[in_st])
        # swing: from this cycle's stance end to the next cycle's stance start
        s = (ph - stance) / (1 - stance)
        z_end = plant_z + slide * (stance / 2 * period)
        z_next = plant_z + stride - slide * (stance / 2 * period)
        sm = s * s * (3 - 2 * s)
        sw = ~in_st
        a[sw, 2] = z_end[sw] + sm[sw] * (z_next[sw] - z_end[sw])
        a[sw, 1] = 0.08 + 0.12 * np.sqrt(np.sin(np.pi * s[sw]))
        fwd = np.tile([0.0, 0.0, 1.0], (frames, 1))
        kn, an = two_bone_ik(j[:, hip], a, j[:, hip] + fwd, 0.4, 0.4, fwd)
        j[:, knee], j[:, ank], j[:, toe] = kn, an, an + FOOT
    j[..., 1] -= sink
    return j


def test_two_bone_ik_keeps_lengths_and_plane():
    rng = np.random.default_rng(0)
    hip = rng.normal(size=(50, 3))
    tgt = hip + rng.normal(size=(50, 3)) * 0.5
    ref = hip + rng.normal(size=(50, 3))
    knee, ankle = two_bone_ik(hip, tgt, ref, 0.4, 0.35)
    assert np.allclose(np.linalg.norm(knee - hip, axis=-1), 0.4, atol=1e-9)
    assert np.allclose(np.linalg.norm(ankle - knee, axis=-1), 0.35, atol=1e-9)
    n = np.cross(tgt - hip, ref - hip)
    assert np.abs((n * (knee - hip)).sum(-1)).max() < 1e-9  # knee in the (hip, target, ref) plane
    reach = np.linalg.norm(tgt - hip, axis=-1) <= 0.75
    assert np.allclose(ankle[reach], tgt[reach], atol=1e-9)
    assert (np.linalg.norm(ankle - hip, axis=-1) <= 0.75 + 1e-9).all()  # unreachable: clamped


def test_clean_gait_does_not_skate_and_sliding_gait_does():
    assert foot_skating_ratio(gait()) <= 0.02
    assert foot_skating_ratio(gait(slide=0.8)) >= 0.3


def test_lock_removes_skating_and_keeps_leg_lengths():
    raw = gait(slide=0.8, sink=0.1)
    assert raw[..., 1].min() < -0.05
    out = clean_motion(raw, method="lock")
    assert foot_skating_ratio(ground(raw)) >= 0.3
    assert foot_skating_ratio(out) <= 0.05
    L = leg_bone_lengths(out)
    L0 = leg_bone_lengths(raw).mean(0)
    assert np.abs(L - L0).max() < 1e-3  # thigh, shin, foot within 1 mm
    assert out[..., 1].min() > -0.01
    # the pins land where the clean gait plants its feet (mid-stance)
    ref = gait()
    st = detect_contacts(ground(raw))
    n = 0
    for k, toe in enumerate((10, 11)):
        for s, e in _intervals(st[:, k]):
            if s == 0 or e == len(raw) - 1:
                continue  # cut by the clip ends: its middle is not mid-stance
            n += 1
            assert np.abs(out[s:e + 1, toe][:, [0, 2]] - ref[s:e + 1, toe][:, [0, 2]]).max() < 0.06
    assert n >= 4
    # upper body and pelvis only shifted vertically
    up = [0, 1, 2, 3, 6, 9, 12, 15, 16, 17]
    assert np.allclose(out[:, up], ground(raw)[:, up])


def test_ground_per_clip_and_smooth():
    raw = gait(sink=0.18)
    g = ground(raw)
    assert abs(g[:, [7, 8, 10, 11], 1].min()) < 1e-12 and g[..., 1].min() > -0.01
    assert np.allclose(g - raw, (g - raw)[:1, :1])  # one vertical shift for the clip
    assert np.allclose((g - raw)[..., [0, 2]], 0)
    drift = raw.copy()
    drift[..., 1] += np.linspace(0, 0.1, len(raw))[:, None]
    s = ground(drift, mode="smooth")
    assert s[..., 1].min() > -0.01
    assert abs(s[:, [10, 11], 1].min(1)).max() < 0.03  # a foot near the floor in every frame
    with pytest.raises(ValueError):
        ground(raw, mode="bogus")


def test_no_contact_motion_only_shifted():
    j = gait()
    j[..., 1] += 0.3  # airborne the whole clip (e.g. a jump), then grounded as a clip
    flags = np.zeros((len(j), 2), bool)
    out = clean_motion(j, contacts=flags, method="lock")
    assert np.allclose(out, ground(j))
    with pytest.raises(ValueError, match="method='lock' only"):
        clean_motion(j, contacts=flags)
    with pytest.raises(ValueError, match="plant"):
        clean_motion(j, method="bogus")
    # and with the heuristic on a motion whose feet always move fast: nothing pinned
    fast = gait(speed=1.0)
    fast[..., 2] += np.arange(len(fast))[:, None] * 0.2  # +4 m/s
    g = ground(fast)
    out2, fl = lock_feet(g, return_contacts=True)
    assert not fl.any() and np.allclose(out2, g)


def test_contact_labels_and_blending():
    raw = ground(gait(slide=0.8))
    T = len(raw)
    heur = detect_contacts(raw)
    lab = np.repeat(heur.astype(float), 2, axis=1)  # (T, 4): l ankle, l toe, r ankle, r toe
    assert (detect_contacts(raw, lab) == heur).all()
    with pytest.raises(ValueError):
        detect_contacts(raw, np.zeros((T, 3)))
    out = lock_feet(raw, lab, blend=3)
    # no pops: the largest per-frame toe step is about that of the planted reference gait (whose
    # swing covers the whole stride; the sliding one covered part of it on the ground)
    step = np.linalg.norm(np.diff(out[:, [10, 11]], axis=0), axis=-1).max()
    step_ref = np.linalg.norm(np.diff(gait()[:, [10, 11]], axis=0), axis=-1).max()
    assert step <= step_ref * 1.5
    # torch in, torch out
    import torch
    tout = clean_motion(torch.as_tensor(raw, dtype=torch.float32))
    assert isinstance(tout, torch.Tensor) and tout.dtype == torch.float32


UPPER = [0, 1, 2, 3, 6, 9, 12, 15, 16, 17, 18, 19, 20, 21]


def _max_toe_step(j):
    return np.linalg.norm(np.diff(j[:, [10, 11]], axis=0), axis=-1).max()


def test_two_bone_ik_front_mirrors_a_knee_behind_the_leg():
    """A reference knee that swings from the leg's front to behind it (the model's knee does): with
    ``front`` the knee stays in front and moves smoothly; without it the knee jumps across the leg."""
    T = 41
    hip = np.zeros((T, 3))
    tgt = np.tile([0.0, -0.6, 0.0], (T, 1))  # a bent leg, hip-ankle 0.6 m of 0.8
    fwd = np.tile([0.0, 0.0, 1.0], (T, 1))
    side = np.linspace(0.3, -0.3, T)  # the reference knee moves from 0.3 m in front to 0.3 m behind
    ref = np.stack([np.full(T, 0.005), np.full(T, -0.3), side], -1)
    knee, _ = two_bone_ik(hip, tgt, ref, 0.4, 0.4, fwd, bias=0.1, front=True)
    assert knee[:, 2].min() > 0.2  # bends forward every frame
    assert np.linalg.norm(np.diff(knee, axis=0), axis=-1).max() < 0.05
    flipped, _ = two_bone_ik(hip, tgt, ref, 0.4, 0.4, fwd, bias=0.0)
    assert flipped[-1, 2] < -0.2 and np.linalg.norm(np.diff(flipped, axis=0), axis=-1).max() > 0.3


def test_plant_keeps_a_clean_gait():
    ref = ground(gait())
    out, flags = plant_feet(ref, return_contacts=True)
    assert foot_skating_ratio(out) == 0.0
    n = 0
    for k, toe in enumerate((10, 11)):
        for s, e in _intervals(flags[:, k]):
            n += 1  # planted where the gait plants its toes, in every stance frame
            assert np.abs(out[s:e + 1, toe] - ref[s:e + 1, toe]).max() < 5e-3
    assert n >= 8
    assert foot_contact_shares(out)["support"] == 1.0
    assert _max_toe_step(out) <= 1.5 * _max_toe_step(ref)  # min-jerk swing, no pop
    assert np.allclose(out[:, UPPER], ref[:, UPPER])


def test_plant_turns_sliding_feet_into_steps():
    raw = gait(slide=0.8, sink=0.1)
    assert foot_skating_ratio(ground(raw, mode="robust")) >= 0.3
    out = clean_motion(raw)
    _, flags = plant_feet(ground(raw, mode="robust"), return_contacts=True)
    assert foot_skating_ratio(out) <= 0.05
    shares = foot_contact_shares(out)
    assert shares["support"] >= 0.75 and shares["per_foot"] >= 0.5  # standing, not floating
    for k, toe in enumerate((10, 11)):
        for s, e in _intervals(flags[:, k]):
            seg = out[s:e + 1, toe]
            assert np.abs(seg - seg[0]).max() < 1e-9 and abs(seg[0, 1]) < 1e-9  # one pin, on the floor
    assert np.abs(leg_bone_lengths(out) - leg_bone_lengths(raw).mean(0)).max() < 1e-3
    assert out[:, [7, 8, 10, 11], 1].min() > -1e-6
    assert _max_toe_step(out) <= 2.0 * _max_toe_step(gait())
    g = ground(raw, mode="robust")
    assert np.allclose(out[:, UPPER], g[:, UPPER])


def test_plant_steps_gliding_feet_that_lock_leaves():
    j = gait(speed=0.0)
    j[..., 2] += np.arange(len(j))[:, None] * 0.06  # the whole body glides at 1.2 m/s, feet on the floor
    assert foot_skating_ratio(clean_motion(j, method="lock")) >= 0.8  # never slow: hardly a contact found
    out = clean_motion(j)
    assert foot_skating_ratio(out) <= 0.05
    assert foot_contact_shares(out)["per_foot"] >= 0.4


def test_plant_swings_last_a_human_step_when_the_body_drifts_slowly():
    j = gait(speed=0.0, frames=120)
    j[..., 2] += np.arange(len(j))[:, None] * 0.015  # stepping in place while the body drifts at 0.3 m/s
    g = ground(j)
    out, flags = plant_feet(g, return_contacts=True)
    for k in range(2):
        runs = _intervals(flags[:, k])
        assert len(runs) >= 3
        assert all(s1 - e0 - 1 >= 6 for (_, e0), (s1, _) in zip(runs[:-1], runs[1:]))  # >= 0.3 s swings
    hurried = plant_feet(g, min_swing=2)  # the foot jumps to its next pin in 0.1 s
    assert jitter(out) < 0.8 * jitter(hurried)


def test_plant_lifts_a_foot_that_slides_on_after_its_last_stance():
    j = gait(speed=0.0, frames=60)
    j[-12:, :, 2] += np.arange(1, 13)[:, None] * 0.04  # body and feet glide at 0.8 m/s over the last 0.6 s
    assert foot_skating_ratio(clean_motion(j)) == 0.0
    assert foot_skating_ratio(clean_motion(j, edge_frames=3)) > 0.0  # a slow lift leaves it sliding low


def test_plant_leaves_airborne_motion_alone():
    j = gait()
    j[..., 1] += 0.3
    assert np.allclose(plant_feet(j), j)


def test_heel_roll_reaches_a_hip_past_the_flat_foot():
    toe = np.array([0.0, 0.0, 0.0])
    flat = np.array([0.0, 0.05, -0.13])
    l3 = np.linalg.norm(flat)
    near = np.array([0.0, 0.8, -0.1])
    a, ok = _rolled_ankle(near, toe, flat, l3, 0.85, np.radians(50))
    assert ok and np.allclose(a, flat)
    far = np.array([0.0, 0.8, 0.35])  # hip ahead: the flat ankle is 0.91 m away
    a, ok = _rolled_ankle(far, toe, flat, l3, 0.85, np.radians(50))
    assert ok and np.linalg.norm(a - far) <= 0.85 + 1e-9 and abs(np.linalg.norm(a - toe) - l3) < 1e-9
    assert a[1] > flat[1] and (a[1] - toe[1]) / l3 <= np.sin(np.radians(50)) + 1e-9  # heel up, bounded
    _, ok = _rolled_ankle(np.array([0.0, 0.8, 0.9]), toe, flat, l3, 0.85, np.radians(50))
    assert not ok  # out of reach even on the toes: the stance must end


def test_a_clamped_leg_tilts_its_toe_up_not_under_the_floor():
    # an IK-clamped ankle 5 cm up whose foot points steeply down would put the toe 7 cm under the floor
    ankle = np.array([[0.0, 0.05, 0.0], [0.0, 0.30, 0.0]])
    d = np.array([[0.0, -0.86, 0.5], [0.0, -0.86, 0.5]])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    out = _toe_above_floor(ankle, d, 0.14, 0.0, np.array([[0.0, 0.0, 1.0]] * 2))
    tip = ankle + out * 0.14
    assert abs(tip[0, 1]) < 1e-9 and tip[0, 2] > 0  # on the floor, still pointing forward
    assert np.allclose(np.linalg.norm(out, axis=-1), 1.0)
    assert np.allclose(out[1], d[1])  # a foot high enough is left alone


def test_smooth_path_removes_jitter_and_keeps_ends_and_kept_frames():
    import torch
    from gmd_ros.motion.cleanup import smooth_path
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 80)[:, None]
    clean = np.concatenate([3.0 * t, np.sin(3.0 * t)], 1)
    noisy = clean + rng.normal(0.0, 0.03, clean.shape)
    out = smooth_path(noisy, 2.0, keep=[30])
    for k in (0, 30, 79):
        np.testing.assert_allclose(out[k], noisy[k], atol=1e-12)
    # frame-to-frame jitter (second difference) drops > 10x; the path stays near the clean one
    assert np.abs(np.diff(out, 2, axis=0)).mean() < 0.1 * np.abs(np.diff(noisy, 2, axis=0)).mean()
    assert np.abs(out - clean).mean() < np.abs(noisy - clean).mean()
    # a straight line at constant speed is unchanged (point-reflected ends continue the trend)
    np.testing.assert_allclose(smooth_path(clean[:, :1] * [1.0, 2.0], 3.0), clean[:, :1] * [1.0, 2.0], atol=1e-12)
    z = torch.tensor(np.stack([noisy, noisy + 1.0]), dtype=torch.float32)
    zs = smooth_path(z, 2.0)
    assert isinstance(zs, torch.Tensor) and zs.shape == z.shape and zs.dtype == torch.float32
    assert smooth_path(noisy, 0.0) is noisy


def test_continue_tail_replaces_the_last_frames_by_the_curve_before_them():
    import torch
    from gmd_ros.motion.cleanup import continue_tail
    t = torch.arange(40, dtype=torch.float64)[:, None]
    curve = torch.cat([0.05 * t, 0.002 * t ** 2], 1)                     # a quadratic path
    bent = curve.clone()
    bent[-3:] += torch.tensor([[0.05, -0.02], [0.1, 0.08], [-0.2, 0.3]], dtype=torch.float64)
    out = continue_tail(bent[None].float(), 3, 8)[0].double()
    torch.testing.assert_close(out, curve, atol=1e-4, rtol=0)             # the tail is the curve again
    torch.testing.assert_close(out[:-3], bent[:-3], atol=1e-6, rtol=0)    # nothing before it moves
    short = bent[:10]
    assert continue_tail(short, 3, 8) is short


def test_snap_to_keyframes_is_exact_smooth_and_local():
    import torch
    from gmd_ros.motion.cleanup import snap_to_keyframes
    T = 80
    path = np.stack([np.linspace(0, 4, T), np.zeros(T)], -1)[None].repeat(2, 0)  # (2, T, 2)
    frames = [20, 40, 79]
    targets = path[0, frames] + np.array([[0.05, -0.03], [0.0, 0.04], [-0.02, 0.0]])
    out = snap_to_keyframes(path, frames, targets, sigma=6.0)
    np.testing.assert_allclose(out[:, frames], np.broadcast_to(targets, (2, 3, 2)), atol=1e-6)
    np.testing.assert_allclose(out[:, 0], path[:, 0], atol=1e-6)             # start pinned
    d = out - path
    assert np.abs(d).max() < 0.08                                             # a small correction
    assert np.abs(np.diff(d, axis=1)).max() < 0.02                           # spread, no one-frame pop
    assert np.abs(d[:, 60]).max() < 0.01 and np.abs(d[:, 5]).max() < 0.01     # local: far frames barely move
    # a frame named twice: the last target wins; torch in, torch out
    zt = torch.tensor(path, dtype=torch.float32)
    o2 = snap_to_keyframes(zt, [30, 30], np.array([[9.0, 9.0], [1.5, 0.1]]))
    assert isinstance(o2, torch.Tensor) and torch.allclose(o2[:, 30], torch.tensor([1.5, 0.1]), atol=1e-5)
    assert snap_to_keyframes(path, [], np.zeros((0, 2))) is path
