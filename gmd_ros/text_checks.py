"""Does a motion do what its text asks?  One check per behaviour of the procedural data.

Pure numpy.  Every check takes joints ``(T, 22, 3)`` in the HumanML3D frame (y up, metres, 20 fps,
+x = the person's left when facing +z) and returns a :class:`Verdict`.  The measures behind them
(:func:`measure`):

* ground speed: the root's frame-to-frame ground displacement times 20, Gaussian-smoothed over
  ``SPEED_SIGMA`` frames (the gait's sway and bob averaged out); *final speed* is its mean over the
  last 0.5 s, *drift* the largest ground distance of the root from where it started;
* body yaw: the heading of the hip line plus the shoulder line (left minus right joint, turned 90
  degrees about up; the shoulders steady the short hip line), unwrapped and smoothed over
  ``YAW_SIGMA`` frames so that the pelvis twist of each step is gone; *net yaw* is its mean over
  the last 0.5 s minus its mean over the first 0.5 s (+ = turned to the person's left);
* body-frame travel: each frame's ground velocity projected on the smoothed heading (forward) and
  on the left direction (lateral, + = left), summed over time;
* heading reversals: turns of the smoothed yaw of at least ``REVERSAL_DEG`` degrees against the
  previous turn (a zigzag has two or more, an s-curve one or more, a circle none);
* arms: the share of frames in which each wrist is above its shoulder (above the head for "arms
  up"), the distance between the wrists and between the elbows (hands on the hips: wrists closer
  together than hanging arms, elbows out);
* jump: the highest frame in which both feet are off the floor (the lowest of the ankle / toe
  heights above the clip's floor, its 2nd percentile of foot heights).

Left/right checks also report the side the motion took (``Verdict.side``: +1 left, -1 right,
0 neither), so that a benchmark can count left/right plans on the correct side.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

FPS = 20
SPEED_SIGMA = 4.0
YAW_SIGMA = 8.0
REVERSAL_DEG = 20.0
STAND_DRIFT = 0.3  # m: the farthest a "stand" motion's root goes from where it started

# HumanML3D joint indices
PELVIS, L_HIP, R_HIP = 0, 1, 2
L_ANKLE, R_ANKLE, L_FOOT, R_FOOT = 7, 8, 10, 11
HEAD, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST = 15, 16, 17, 18, 19, 20, 21

__all__ = ["Verdict", "Measures", "measure", "CHECKS", "BEHAVIOURS", "LEFT_RIGHT", "check", "MIRROR_OF",
           "behaviours_of_program", "smooth", "asks_to_stand", "STAND_DRIFT"]


@dataclass
class Verdict:
    ok: bool
    why: str
    side: Optional[int] = None  # left/right behaviours: +1 left, -1 right, 0 neither


def smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 with edge values repeated (as scipy's mode='nearest')."""
    x = np.asarray(x, dtype=np.float64)
    if sigma <= 0 or len(x) < 2:
        return x.copy()
    r = int(np.ceil(4 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    pad = [(r, r)] + [(0, 0)] * (x.ndim - 1)
    xp = np.pad(x, pad, mode="edge")
    out = np.zeros_like(x)
    for i, w in enumerate(k):
        out += w * xp[i:i + len(x)]
    return out


@dataclass
class Measures:
    T: int
    speed: np.ndarray  # (T-1,) smoothed ground speed (m/s)
    yaw: np.ndarray  # (T,) smoothed unwrapped body yaw (rad, + = left)
    net_yaw_deg: float
    drift: float  # m
    path_len: float  # m
    fwd_disp: float  # m travelled along the body's forward direction
    lat_disp: float  # m travelled along the body's left direction
    final_speed: float  # mean over the last 0.5 s
    start_speed: float  # mean over the first 0.5 s
    median_speed: float
    mean_speed: float
    max_speed: float
    reversals: int
    wrist_up: Tuple[float, float]  # (left, right) share of frames with the wrist above its shoulder
    wrist_over_head: Tuple[float, float]  # (left, right) share of frames with the wrist above the head joint
    wrist_span: np.ndarray  # (T,) distance between the wrists (m)
    elbow_span: float  # median distance between the elbows (m)
    feet_air: float  # highest lift of the lower foot (m)
    extras: dict = field(default_factory=dict)


def body_yaw(joints: np.ndarray) -> np.ndarray:
    """Unwrapped heading (rad) of the hip and shoulder lines (their sum, as HumanML3D's facing),
    facing (sin yaw, cos yaw) on the ground (x, z)."""
    across = (joints[:, L_HIP] - joints[:, R_HIP]) + (joints[:, L_SHOULDER] - joints[:, R_SHOULDER])  # to the left
    # forward = across x up  (left (+x) x up (+y) = +z, the facing of the canonical start)
    fx, fz = -across[:, 2], across[:, 0]
    return np.unwrap(np.arctan2(fx, fz))


def count_reversals(yaw: np.ndarray, thresh: float) -> int:
    """Turns of ``yaw`` of at least ``thresh`` (rad) against the turn before (hysteresis)."""
    n, direction = 0, 0
    lo = hi = yaw[0]
    for y in yaw[1:]:
        hi, lo = max(hi, y), min(lo, y)
        if direction >= 0 and hi - y >= thresh:  # fell from a peak
            n += direction > 0
            direction, lo = -1, y
        elif direction <= 0 and y - lo >= thresh:  # rose from a trough
            n += direction < 0
            direction, hi = 1, y
    return int(n)


def measure(joints) -> Measures:
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (22, 3) or len(j) < 4:
        raise ValueError(f"joints must be (T>=4, 22, 3), got {j.shape}")
    T = len(j)
    root = j[:, PELVIS, [0, 2]]
    vel = np.diff(root, axis=0) * FPS
    speed = smooth(np.linalg.norm(vel, axis=-1), SPEED_SIGMA)
    yaw = smooth(body_yaw(j), YAW_SIGMA)
    mid = 0.5 * (yaw[1:] + yaw[:-1])
    f = np.stack([np.sin(mid), np.cos(mid)], -1)
    left = np.stack([np.cos(mid), -np.sin(mid)], -1)
    n_end = min(10, len(speed))
    up = j[:, [L_WRIST, R_WRIST], 1] > j[:, [L_SHOULDER, R_SHOULDER], 1]
    over = j[:, [L_WRIST, R_WRIST], 1] > j[:, [HEAD], 1]
    feet_h = j[:, [L_ANKLE, L_FOOT, R_ANKLE, R_FOOT], 1]
    floor = np.percentile(feet_h.min(axis=1), 2)
    lower_foot = np.minimum(feet_h[:, :2].min(axis=1), feet_h[:, 2:].min(axis=1)) - floor
    return Measures(
        T=T, speed=speed, yaw=yaw,
        net_yaw_deg=float(np.rad2deg(np.mean(yaw[-n_end:]) - np.mean(yaw[:n_end]))),
        drift=float(np.max(np.linalg.norm(root - root[0], axis=-1))),
        path_len=float(np.sum(np.linalg.norm(vel, axis=-1)) / FPS),
        fwd_disp=float(np.sum(np.sum(vel * f, -1)) / FPS),
        lat_disp=float(np.sum(np.sum(vel * left, -1)) / FPS),
        final_speed=float(np.mean(speed[-n_end:])), start_speed=float(np.mean(speed[:n_end])),
        median_speed=float(np.median(speed)), mean_speed=float(np.mean(speed)), max_speed=float(np.max(speed)),
        reversals=count_reversals(yaw, np.deg2rad(REVERSAL_DEG)),
        wrist_up=(float(np.mean(up[:, 0])), float(np.mean(up[:, 1]))),
        wrist_over_head=(float(np.mean(over[:, 0])), float(np.mean(over[:, 1]))),
        wrist_span=np.linalg.norm(j[:, L_WRIST] - j[:, R_WRIST], axis=-1),
        elbow_span=float(np.median(np.linalg.norm(j[:, L_ELBOW] - j[:, R_ELBOW], axis=-1))),
        feet_air=float(np.max(lower_foot)),
    )


# ------------------------------------------------------------------------------------ checks
def _v(ok: bool, why: str, side: Optional[int] = None) -> Verdict:
    return Verdict(bool(ok), why, side)


def _forward_share(m: Measures) -> float:
    return m.fwd_disp / max(m.path_len, 1e-6)


def _pace(lo: float, hi: float) -> Callable[[Measures], Verdict]:
    def fn(m: Measures) -> Verdict:
        fs = _forward_share(m)
        return _v(lo <= m.median_speed <= hi and fs >= 0.7,
                  f"median speed {m.median_speed:.2f} m/s (wanted {lo}-{hi}), forward share {fs:.2f} (>= 0.7)")
    return fn


def stand(m: Measures) -> Verdict:
    return _v(m.drift <= STAND_DRIFT and abs(m.net_yaw_deg) <= 30,
              f"drift {m.drift:.2f} m (<= 0.3), net yaw {m.net_yaw_deg:+.0f} deg (|.| <= 30)")


def backwards(m: Measures) -> Verdict:
    fs = _forward_share(m)
    return _v(fs <= -0.7 and m.mean_speed >= 0.25,
              f"forward share {fs:+.2f} (<= -0.7), mean speed {m.mean_speed:.2f} m/s (>= 0.25)")


def _lateral_side(m: Measures) -> int:
    if abs(m.lat_disp) < 0.5 or abs(m.lat_disp) < 1.5 * abs(m.fwd_disp):
        return 0
    return 1 if m.lat_disp > 0 else -1


def _sidestep(want: int) -> Callable[[Measures], Verdict]:
    def fn(m: Measures) -> Verdict:
        side = _lateral_side(m)
        return _v(side == want and abs(m.net_yaw_deg) <= 45,
                  f"lateral {m.lat_disp:+.2f} m vs forward {m.fwd_disp:+.2f} m (want {'+' if want > 0 else '-'}"
                  f"|lat| >= 0.5 and >= 1.5 |fwd|), net yaw {m.net_yaw_deg:+.0f} deg (|.| <= 45)", side)
    return fn


def _yaw_side(m: Measures, lo: float) -> int:
    return 0 if abs(m.net_yaw_deg) < lo else (1 if m.net_yaw_deg > 0 else -1)


def _turn(want: int) -> Callable[[Measures], Verdict]:
    def fn(m: Measures) -> Verdict:
        side = _yaw_side(m, 30)
        return _v(side == want and abs(m.net_yaw_deg) <= 200,
                  f"net yaw {m.net_yaw_deg:+.0f} deg (want {'+' if want > 0 else '-'}30..200)", side)
    return fn


def turn_around(m: Measures) -> Verdict:
    a = abs(m.net_yaw_deg)
    return _v(130 <= a <= 230, f"net yaw {m.net_yaw_deg:+.0f} deg (|.| in 130..230)")


def spin(m: Measures) -> Verdict:
    a = abs(m.net_yaw_deg)
    return _v(a >= 290 and m.drift <= 1.0, f"net yaw {m.net_yaw_deg:+.0f} deg (|.| >= 290), drift {m.drift:.2f} m (<= 1)")


def _curve(want: int) -> Callable[[Measures], Verdict]:
    def fn(m: Measures) -> Verdict:
        side = _yaw_side(m, 30)
        return _v(side == want and m.mean_speed >= 0.3 and m.reversals == 0,
                  f"net yaw {m.net_yaw_deg:+.0f} deg (want {'+' if want > 0 else '-'}>=30), "
                  f"{m.reversals} reversals (0), mean speed {m.mean_speed:.2f} (>= 0.3)", side)
    return fn


def circle(m: Measures) -> Verdict:
    return _v(abs(m.net_yaw_deg) >= 80 and m.reversals == 0 and m.mean_speed >= 0.3,
              f"net yaw {m.net_yaw_deg:+.0f} deg (|.| >= 80), {m.reversals} reversals (0), "
              f"mean speed {m.mean_speed:.2f} (>= 0.3)")


def _weave(n: int) -> Callable[[Measures], Verdict]:
    def fn(m: Measures) -> Verdict:
        return _v(m.reversals >= n and m.mean_speed >= 0.3 and _forward_share(m) >= 0.5,
                  f"{m.reversals} heading reversals (>= {n}), mean speed {m.mean_speed:.2f} (>= 0.3), "
                  f"forward share {_forward_share(m):.2f} (>= 0.5)")
    return fn


def start(m: Measures) -> Verdict:
    return _v(m.start_speed <= 0.3 and m.final_speed >= 0.5,
              f"first 0.5 s {m.start_speed:.2f} m/s (<= 0.3), last 0.5 s {m.final_speed:.2f} m/s (>= 0.5)")


def stop(m: Measures) -> Verdict:
    return _v(m.max_speed >= 0.5 and m.final_speed < 0.15,
              f"top speed {m.max_speed:.2f} m/s (>= 0.5), last 0.5 s {m.final_speed:.2f} m/s (< 0.15)")


def stop_and_go(m: Measures) -> Verdict:
    s = m.speed
    half = max(1, len(s) // 2)
    peak = int(np.argmax(s[:half]))
    first = float(s[peak])
    end = max(peak + 1, len(s) - 10)
    dip = float(np.min(s[peak:end]))
    return _v(first >= 0.5 and dip <= 0.4 * first and m.final_speed >= 0.4,
              f"speed {first:.2f} m/s in the first half (>= 0.5), then down to {dip:.2f} (<= 0.4 x), then {m.final_speed:.2f} at the end (>= 0.4)")


def _wave(want: int) -> Callable[[Measures], Verdict]:
    def fn(m: Measures) -> Verdict:
        lu, ru = m.wrist_up
        named, other = (lu, ru) if want > 0 else (ru, lu)
        side = 0
        if max(lu, ru) >= 0.3:
            side = 1 if lu > ru else -1
            if min(lu, ru) >= 0.3:
                side = 0  # both hands up
        return _v(named >= 0.3 and other <= 0.1,
                  f"{'left' if want > 0 else 'right'} wrist above its shoulder in {named:.0%} of frames (>= 30 %), "
                  f"the other in {other:.0%} (<= 10 %)", side)
    return fn


def arms_up(m: Measures) -> Verdict:
    lu, ru = m.wrist_over_head
    return _v(min(lu, ru) >= 0.5, f"wrists above the head in {lu:.0%} / {ru:.0%} of frames (>= 50 % each)")


def hands_on_hips(m: Measures) -> Verdict:
    ws = float(np.median(m.wrist_span))
    return _v(ws <= 0.42 and m.elbow_span >= 0.55,
              f"median wrist span {ws:.2f} m (<= 0.42: hands at the hips), elbow span {m.elbow_span:.2f} m "
              f"(>= 0.55: elbows out)")


def arms_out(m: Measures) -> Verdict:
    share = float(np.mean(m.wrist_span >= 1.1))
    return _v(share >= 0.5, f"wrists >= 1.1 m apart in {share:.0%} of frames (>= 50 %)")


def jump(m: Measures) -> Verdict:
    return _v(m.feet_air >= 0.06 and m.fwd_disp >= 0.2 and m.mean_speed <= 1.0,
              f"both feet off the floor by {m.feet_air:.2f} m (>= 0.06), forward {m.fwd_disp:+.2f} m (>= 0.2), "
              f"mean speed {m.mean_speed:.2f} m/s (<= 1: a jump, not a run)")


CHECKS: Dict[str, Callable[[Measures], Verdict]] = {
    "stand": stand,
    "walk_slow": _pace(0.3, 1.15), "walk": _pace(0.8, 1.75), "walk_fast": _pace(1.3, 2.4),
    "jog": _pace(1.8, 3.1), "run": _pace(2.4, 4.5),
    "backwards": backwards,
    "sidestep_left": _sidestep(1), "sidestep_right": _sidestep(-1),
    "turn_left": _turn(1), "turn_right": _turn(-1), "turn_around": turn_around, "spin": spin,
    "curve_left": _curve(1), "curve_right": _curve(-1), "circle": circle,
    "s_curve": _weave(1), "zigzag": _weave(2),
    "start": start, "stop": stop, "stop_and_go": stop_and_go,
    "wave_left": _wave(1), "wave_right": _wave(-1),
    "arms_up": arms_up, "hands_on_hips": hands_on_hips, "arms_out": arms_out,
    "jump": jump,
}
BEHAVIOURS: List[str] = list(CHECKS)
# left/right behaviours and the side (+1 left) they ask for
LEFT_RIGHT: Dict[str, int] = {"sidestep_left": 1, "sidestep_right": -1, "turn_left": 1, "turn_right": -1,
                              "curve_left": 1, "curve_right": -1, "wave_left": 1, "wave_right": -1}
MIRROR_OF: Dict[str, str] = {}
for _a, _b in (("sidestep_left", "sidestep_right"), ("turn_left", "turn_right"), ("curve_left", "curve_right"),
               ("wave_left", "wave_right")):
    MIRROR_OF[_a], MIRROR_OF[_b] = _b, _a


def check(behaviour: str, joints) -> Verdict:
    """The check of ``behaviour`` on ``joints`` (T, 22, 3)."""
    if behaviour not in CHECKS:
        raise KeyError(f"unknown behaviour {behaviour!r}; known: {', '.join(BEHAVIOURS)}")
    return CHECKS[behaviour](measure(joints))


# ---------------------------------------------------------------- behaviours of a data motion
def _turn_behaviour(side: float, angle: float) -> Optional[str]:
    """The behaviour of a turn descriptor, or None for a slight turn (under 50 degrees, worded
    "turns slightly" / "veers", which has no check)."""
    a = np.rad2deg(abs(float(angle)))
    if a > 300:
        return "spin"
    if a > 150:
        return "turn_around"
    if a < 50:
        return None
    return "turn_left" if side > 0 else "turn_right"


def behaviours_of_program(action: str, desc: Sequence, style: str = "none") -> List[str]:
    """The checked behaviours of a procedural motion (``synth.Program``'s action, caption descriptors
    and style); [] for motions whose words no check covers (e.g. a slight veer)."""
    kinds = [k for k, _ in desc]
    p0 = desc[0][1] if desc else {}
    side = lambda p: "left" if p["side"] > 0 else "right"  # noqa: E731
    if action == "walk":
        return [{"slow": "walk_slow", "normal": "walk", "fast": "walk_fast"}.get(p0.get("speed"), "walk")]
    if action in ("jog", "run"):
        return [action]
    if action == "walk_backward":
        return ["backwards"]
    if action == "sidestep":
        return ["sidestep_" + side(p0)]
    if action == "arc":
        return ["curve_" + side(p0)]
    if action in ("circle", "s_curve", "zigzag", "start", "stop", "stop_and_go", "jump", "stand"):
        return [action]
    if action in ("turn_in_place", "walk_turn", "run_turn", "goto"):
        out = []
        for k, p in desc:
            if k in ("turn", "turn_place"):
                b = _turn_behaviour(p["side"], p["angle"])
                if b is not None:
                    out.append(b)
        if "stop" in kinds:
            out.append("stop")
        return out
    if action == "walk_style":
        return {"wave_l": ["wave_left"], "wave_r": ["wave_right"], "arms_up": ["arms_up"],
                "hands_hips": ["hands_on_hips"], "arms_out": ["arms_out"]}.get(style, [])
    return []


# ------------------------------------------------------------------- what a request's text asks
_STAND_WORDS = re.compile(r"\b(stands?|standing|still|stays?|staying|remains?|in place|in one spot|on the spot|"
                          r"motionless|stationary|idle|idles|waits?|waiting|not moving|without moving|"
                          r"does not move|doesn't move|not going anywhere)\b")
_NEGATED_MOTION = re.compile(r"\b(not moving|without moving|does not move|doesn't move|not going anywhere|"
                             r"without walking|not walking)\b")
_MOTION_WORDS = re.compile(r"\b(walk\w*|run\w*|ran|jog\w*|jump\w*|hop\w*|step\w*|mov\w*|go|goes|going|went|"
                           r"head\w*|turn\w*|spin\w*|rotat\w*|pivot\w*|circl\w*|curv\w*|zigzag\w*|sidestep\w*|"
                           r"pirouett\w*|twirl\w*|shuffl\w*|stroll\w*|march\w*|sprint\w*|dash\w*|travel\w*|continu\w*|then|forward|"
                           r"backward\w*|ahead|across|toward\w*|away|approach\w*|leav\w*|starts?|begins?|sets? off)\b")


def asks_to_stand(text: str) -> bool:
    """True when ``text`` asks the body to stay where it is: a stand word ("stands still", "in
    place", "motionless", "waits", "without moving", ...) and no word of travel or turning
    ("walks", "then", "turns", "starts", ...; "without moving" and the like are not travel).  "a
    person stands still" and "a person waves their left hand while standing" ask it; "a person
    stands still and then walks forward" and "someone turns around where they stand" do not."""
    t = " ".join(re.findall(r"[a-z']+", text.lower()))
    if not _STAND_WORDS.search(t):
        return False
    return not _MOTION_WORDS.search(_NEGATED_MOTION.sub(" ", t))
