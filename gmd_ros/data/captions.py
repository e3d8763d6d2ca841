"""Caption templates for the procedural motions, and HumanML3D text-file lines.

A motion is described by a list of descriptors ``(kind, params)`` made by ``synth.make_program``;
:func:`make_captions` turns them into three different sentences (as HumanML3D has about three per
motion).  Words follow the motion: speed words from the actual speed category, "backwards" only for
backward motion, left / right from the sign of the turn (+ = the person's left).

Three phrasings: ``"v1"`` (the templates of the first data set, the default, pinned by the
generator's golden test); ``"v2"``, which half the time words a clause with one of :data:`EXTRA`
instead (more ways to say each behaviour; a bare "stands still" for standing); and ``"v3"``, which
half the time words it with one of :data:`phrasings.EXTRA3` (about 20 per behaviour) and else as
v2, with the subjects and joiners of :mod:`phrasings` beside the v1 ones.
:func:`mirror_caption` swaps the sides' words for a mirrored motion.
"""
from __future__ import annotations

import re

import numpy as np

from gmd_ros.data import phrasings

SUBJECTS = ["a person", "a person", "a person", "someone", "a man", "a woman", "the person", "a figure"]
JOINERS = [" and then ", ", then ", " and ", " before he ", ", and then "]

SPEED_ADV = {
    "slow": ["slowly", "at a slow pace", "leisurely", "slowly and calmly", "at a relaxed pace"],
    "normal": ["", "", "at a normal pace", "at a steady pace", "casually"],
    "fast": ["quickly", "briskly", "fast", "at a brisk pace", "hurriedly"],
}


def _pick(rng, options):
    return options[int(rng.integers(len(options)))]


def _side(s):
    return "left" if s > 0 else "right"


def _turn_amount(angle, rng):
    a = abs(float(angle))
    if a > np.deg2rad(300):
        return _pick(rng, ["turns all the way around", "spins around a full circle", "turns a full circle"]), True
    if a > np.deg2rad(150):
        return _pick(rng, ["turns around", "turns back", "turns around completely"]), True
    if a < np.deg2rad(50):
        return _pick(rng, ["turns slightly", "veers", "turns a little"]), False
    if a > np.deg2rad(110):
        return _pick(rng, ["turns sharply", "makes a sharp turn", "turns hard"]), False
    return _pick(rng, ["turns", "makes a turn", "turns"]), False


def _adv(rng, cat):
    return _pick(rng, SPEED_ADV.get(cat, [""]))


def _join(*parts):
    return " ".join(p for p in parts if p).strip()


# v2 phrasings per descriptor kind; "{s}" is the side ("left" / "right"), "{hand}" the waving hand.
# Each starts with a verb whose "-s" drops for "before they ..." (make_caption).
EXTRA = {
    "stand": ["stands still", "stands in one place", "holds still", "stays still"],
    "stand_shift": ["stands still", "stands still in place", "stands in one place", "stands on the spot",
                    "holds still", "stays still", "stands without walking", "stands quietly",
                    "keeps standing still"],
    "stop": ["stops moving", "stops and stands still", "stops and waits", "slows down to a stop",
             "stops and stays still", "stands still after that"],
    "walk_again": ["moves on again", "walks on after that", "walks off again"],
    "sidestep": ["steps to the {s}", "walks sideways to the {s}", "takes side steps to the {s}",
                 "side steps {s}", "moves {s} sideways", "steps over to the {s}", "sidesteps {s}"],
    "turn": ["turns toward the {s}", "takes a {s} turn", "makes a {s} turn", "swings {s}"],
    "turn_place": ["turns toward the {s}", "pivots to the {s}", "turns {s} on the spot"],
    "turn_around": ["turns around", "turns around in place", "faces the other way",
                    "turns back the way they came"],
    "wave": ["waves the {hand} hand", "waves with their {hand} hand", "raises their {hand} hand to wave",
             "gives a wave with the {hand} hand"],
    "backward": ["walks backward slowly", "moves backward", "retreats backwards"],
}


def _extra(kind: str, p: dict, rng, phrasing: str):
    """A v2 phrasing of the clause, or None (v1; or the coin says keep the v1 templates)."""
    if phrasing == "v1":
        return None
    if phrasing not in ("v2", "v3"):
        raise ValueError(f"unknown caption phrasing {phrasing!r} (v1, v2 or v3)")
    key = kind
    if kind in ("turn", "turn_place") and abs(float(p["angle"])) > np.deg2rad(150) and \
            abs(float(p["angle"])) <= np.deg2rad(300):
        key = "turn_around"
    elif kind in ("turn", "turn_place") and abs(float(p["angle"])) < np.deg2rad(50):
        return None  # slight turns keep their "slightly" words
    elif kind == "style" and p.get("style") in ("wave_r", "wave_l"):
        key = "wave"
    if key not in EXTRA or rng.random() < 0.5:
        return None
    s = _side(p["side"]) if "side" in p else ""
    hand = "right" if p.get("style") == "wave_r" else "left"
    out = _pick(rng, EXTRA[key]).format(s=s, hand=hand)
    if key == "turn_around" and "side" in p and rng.random() < 0.5:
        out += f" to the {s}"
    if key == "wave":
        moving = p.get("speed", "normal") != "none"
        out = _pick(rng, [f"{out} while {'walking' if moving else 'standing'}",
                          f"{'walks forward' if moving else 'stands'} and {out}"])
    return out


def _key3(kind: str, p: dict):
    """The :data:`phrasings.EXTRA3` key of a descriptor, or None (slight turns, a standing pose
    style: the earlier templates word them)."""
    cat = p.get("speed", "normal")
    if kind == "walk":
        return {"slow": "walk_slow", "fast": "walk_fast", "jog": "jog", "run": "run"}.get(cat, "walk_normal")
    if kind in ("turn", "turn_place"):
        a = abs(float(p["angle"]))
        if a < np.deg2rad(50):
            return None
        return "spin" if a > np.deg2rad(300) else "turn_around" if a > np.deg2rad(150) else kind
    if kind == "style":
        st = p.get("style")
        if st in ("wave_r", "wave_l"):
            return "wave"
        return None if cat == "none" else {"arms_up": "arms_up", "hands_hips": "hands_hips",
                                             "arms_out": "arms_out"}.get(st)
    return kind if kind in phrasings.EXTRA3 else None


def _extra3(kind: str, p: dict, rng):
    """A v3 phrasing of the clause, or None (the coin says word it as v2, or no key)."""
    key = _key3(kind, p)
    if key is None or rng.random() < 0.5:
        return None
    s = _side(p["side"]) if "side" in p else ""
    hand = "right" if p.get("style") == "wave_r" else "left"
    out = _pick(rng, phrasings.EXTRA3[key]).format(s=s, hand=hand)
    cat = p.get("speed", "normal")
    if key == "turn_around" and "side" in p and rng.random() < 0.5:
        out += f" to the {s}"
    elif key == "wave":
        moving = cat != "none"
        out = _pick(rng, [f"{out} while {'walking' if moving else 'standing'}",
                          f"{'walks forward' if moving else 'stands'} and {out}"])
    elif key in ("backward", "arc", "circle", "s_curve", "zigzag"):
        out = _join(out, _adv(rng, cat))
    return out


def clause(kind: str, p: dict, rng, first: bool, phrasing: str = "v1") -> str:
    """A verb phrase (third person, no subject) for one descriptor."""
    extra = _extra3(kind, p, rng) if phrasing == "v3" else None
    if extra is not None:
        return extra
    extra = _extra(kind, p, rng, phrasing)
    if extra is not None:
        return extra
    cat = p.get("speed", "normal")
    if kind == "walk":
        if cat in ("jog", "run"):
            return clause(cat, p, rng, first, phrasing)
        v = _pick(rng, ["walks", "walks forward", "walks straight ahead", "walks forward", "moves forward",
                        "strolls forward" if cat == "slow" else "walks ahead"])
        if cat == "fast" and rng.random() < 0.4:
            v = _pick(rng, ["walks fast", "hurries forward", "speed walks forward"])
            return v
        return _join(v, _adv(rng, cat))
    if kind == "jog":
        return _pick(rng, ["jogs", "jogs forward", "jogs ahead", "runs at a jogging pace", "jogs lightly forward"])
    if kind == "run":
        return _pick(rng, ["runs", "runs forward", "runs fast", "sprints forward", "runs quickly ahead"])
    if kind == "walk_again":
        return _pick(rng, ["walks again", "starts walking again", "continues walking", "walks on"])
    if kind == "backward":
        return _join(_pick(rng, ["walks backwards", "walks backward", "steps backwards", "moves backwards",
                                 "walks in reverse"]), _adv(rng, cat))
    if kind == "sidestep":
        s = _side(p["side"])
        return _pick(rng, [f"sidesteps to the {s}", f"steps sideways to the {s}", f"shuffles to the {s}",
                           f"side steps to their {s}", f"moves sideways to the {s}"])
    if kind == "turn_place":
        s = _side(p["side"])
        verb, around = _turn_amount(p["angle"], rng)
        if around:
            tail = _pick(rng, [f"to the {s}", f"to their {s}", f"over the {s} shoulder"])
        else:
            tail = _pick(rng, [s, f"to the {s}", f"to their {s}"])
        where = _pick(rng, ["in place", "on the spot", "where they stand", ""])
        return _join(verb, tail, where)
    if kind == "turn":
        s = _side(p["side"])
        verb, around = _turn_amount(p["angle"], rng)
        return _join(verb, _pick(rng, [s, f"to the {s}", f"to their {s}"]))
    if kind == "arc":
        s = _side(p["side"])
        base = "jogs" if cat == "jog" else "walks"
        return _join(_pick(rng, [f"{base} in a curve to the {s}", f"{base} along a {s} curve",
                                 f"{base} forward while curving {s}", f"{base} in an arc to the {s}",
                                 f"curves to the {s} while {'jogging' if cat == 'jog' else 'walking'}"]),
                     _adv(rng, cat) if base == "walks" else "")
    if kind == "circle":
        s = _side(p["side"])
        rot = "counterclockwise" if p["side"] > 0 else "clockwise"
        base = "jogs" if cat == "jog" else "walks"
        return _join(_pick(rng, [f"{base} in a circle", f"{base} around in a circle to the {s}",
                                 f"{base} in a {rot} circle", f"{base} in a circle turning {s}"]),
                     _adv(rng, cat) if base == "walks" else "")
    if kind == "s_curve":
        return _join(_pick(rng, ["walks in an s shape", "walks along an s-shaped curve", "weaves left and right",
                                 "walks in a winding path", f"walks curving {_side(p['side'])} and then {_side(-p['side'])}"]),
                     _adv(rng, cat))
    if kind == "zigzag":
        return _join(_pick(rng, ["walks in a zigzag", "zigzags forward", "walks in a zig zag pattern",
                                 "walks zigzagging left and right"]), _adv(rng, cat))
    if kind == "stand":
        return _pick(rng, ["stands still", "stands for a moment", "waits", "stands in place", "is standing"])
    if kind == "stop":
        return _pick(rng, ["stops", "comes to a stop", "stops walking", "stands still", "halts"])
    if kind == "stand_shift":
        return _pick(rng, ["stands and shifts their weight", "stands in place shifting weight from side to side",
                           "stands still, swaying slightly", "stands idle and shifts weight between feet",
                           "waits in place, rocking from foot to foot"])
    if kind == "jump":
        far = p.get("dist", 0.8) > 0.9
        return _pick(rng, ["jumps forward", "jumps forward with both feet", "leaps forward",
                           "does a long jump forward" if far else "hops forward", "jumps ahead"])
    if kind == "style":
        st = p["style"]
        moving = cat != "none"
        walk = _join(_pick(rng, ["walks", "walks forward", "walks along"]), _adv(rng, cat)) if moving else \
            _pick(rng, ["stands", "stands in place"])
        if st in ("wave_r", "wave_l"):
            hand = "right" if st == "wave_r" else "left"
            w = _pick(rng, [f"waves with the {hand} hand", f"waves their {hand} hand", f"waves {hand} hand",
                            f"raises the {hand} hand and waves"])
            return _pick(rng, [f"{w} while {'walking' if moving else 'standing'}", f"{walk} and {w}",
                               f"{walk} while waving the {hand} hand"])
        if st == "arms_up":
            return _pick(rng, [f"{walk} with both arms raised", f"{walk} holding the arms up",
                               f"raises both arms over the head and {walk.split(' ', 1)[0]}",
                               f"{walk} with hands up in the air"])
        if st == "hands_hips":
            return _pick(rng, [f"{walk} with hands on hips", f"{walk} with both hands on the hips",
                               f"puts hands on hips and {walk.split(' ', 1)[0]}"])
        if st == "arms_out":
            return _pick(rng, [f"{walk} with arms stretched out to the sides", f"{walk} with arms spread wide",
                               f"{walk} holding the arms out like a plane"])
    raise ValueError(f"unknown caption descriptor {kind!r}")


def make_caption(desc, rng, phrasing: str = "v1") -> str:
    v3 = phrasing == "v3"
    subj = _pick(rng, SUBJECTS + phrasings.SUBJECTS3 if v3 else SUBJECTS)
    parts = [clause(k, p, rng, i == 0, phrasing) for i, (k, p) in enumerate(desc)]
    text = parts[0]
    for ph in parts[1:]:
        j = _pick(rng, JOINERS + phrasings.JOINERS3 if v3 else JOINERS)
        if j == " before he ":
            j = " before " + ("she " if subj == "a woman" else "he " if subj == "a man" else "they ")
            ph = re.sub(r"^(\w+?)s\b", r"\1", ph) if j.endswith("they ") else ph
        text += j + ph
    s = f"{subj} {text}".strip()
    s = re.sub(r"\s+", " ", s).replace(" ,", ",")
    return s


def make_captions(desc, rng, n: int = 3, phrasing: str = "v1") -> list[str]:
    """``n`` captions, different from each other where the templates allow."""
    out: list[str] = []
    tries = 0
    while len(out) < n and tries < 12 * n:
        c = make_caption(desc, rng, phrasing)
        tries += 1
        if c not in out:
            out.append(c)
    while len(out) < n:
        out.append(out[-1])
    return out


_SWAP = {"left": "right", "right": "left", "clockwise": "counterclockwise", "counterclockwise": "clockwise",
         "anticlockwise": "clockwise", "leftward": "rightward", "rightward": "leftward",
         "leftwards": "rightwards", "rightwards": "leftwards"}
_SWAP_RE = re.compile(r"\b(" + "|".join(sorted(_SWAP, key=len, reverse=True)) + r")\b", re.IGNORECASE)


def mirror_caption(text: str) -> str:
    """The caption of the mirrored motion: left <-> right (and clockwise <-> counterclockwise)."""
    def sub(m):
        w = m.group(0)
        r = _SWAP[w.lower()]
        return r.capitalize() if w[0].isupper() else r
    return _SWAP_RE.sub(sub, text)


# ------------------------------------------------------------------------------ HumanML3D lines
_POS = {
    "a": "DET", "an": "DET", "the": "DET", "their": "DET", "both": "DET", "all": "DET",
    "and": "CCONJ", "then": "ADV", "while": "SCONJ", "before": "ADP", "to": "ADP", "in": "ADP",
    "on": "ADP", "with": "ADP", "over": "ADP", "around": "ADV", "along": "ADP", "like": "ADP",
    "where": "ADV", "up": "ADV", "out": "ADV", "back": "ADV", "forward": "ADV", "backward": "ADV",
    "backwards": "ADV", "ahead": "ADV", "sideways": "ADV", "again": "ADV", "still": "ADV",
    "slowly": "ADV", "quickly": "ADV", "fast": "ADV", "briskly": "ADV", "casually": "ADV",
    "calmly": "ADV", "lightly": "ADV", "slightly": "ADV", "sharply": "ADV", "hard": "ADV",
    "leisurely": "ADV", "hurriedly": "ADV", "completely": "ADV", "straight": "ADV", "away": "ADV",
    "left": "ADJ", "right": "ADJ", "slow": "ADJ", "normal": "ADJ", "steady": "ADJ", "brisk": "ADJ",
    "relaxed": "ADJ", "sharp": "ADJ", "full": "ADJ", "wide": "ADJ", "little": "ADJ", "idle": "ADJ",
    "he": "PRON", "she": "PRON", "they": "PRON", "someone": "PRON", "from": "ADP", "between": "ADP",
    "is": "AUX", "counterclockwise": "ADV", "clockwise": "ADV", "s": "NOUN", "zig": "NOUN",
}
_VERBS = {
    "walks": "walk", "walk": "walk", "walking": "walk", "runs": "run", "run": "run", "jogs": "jog",
    "jog": "jog", "jogging": "jog", "turns": "turn", "turn": "turn", "turning": "turn", "stops": "stop",
    "stop": "stop", "stands": "stand", "stand": "stand", "standing": "stand", "waits": "wait",
    "sidesteps": "sidestep", "steps": "step", "step": "step", "shuffles": "shuffle", "moves": "move",
    "makes": "make", "veers": "veer", "spins": "spin", "comes": "come", "halts": "halt", "starts": "start",
    "continues": "continue", "jumps": "jump", "leaps": "leap", "hops": "hop", "does": "do",
    "waves": "wave", "waving": "wave", "raises": "raise", "raised": "raise", "puts": "put",
    "holding": "hold", "stretched": "stretch", "spread": "spread", "curves": "curve", "curving": "curve",
    "weaves": "weave", "zigzags": "zigzag", "zigzagging": "zigzag", "sprints": "sprint",
    "strolls": "stroll", "hurries": "hurry", "shifts": "shift", "shifting": "shift", "swaying": "sway",
    "rocking": "rock", "speed": "speed", "winding": "wind", "shaped": "shape",
}


def tokens(text: str) -> str:
    """Simple ``word/POS`` tokens (lemmatised verbs), HumanML3D style."""
    out = []
    for w in re.findall(r"[a-z]+", text.lower()):
        if w in _VERBS:
            out.append(f"{_VERBS[w]}/VERB")
        else:
            out.append(f"{w}/{_POS.get(w, 'NOUN')}")
    return " ".join(out)


def humanml3d_line(text: str, start: float = 0.0, end: float = 0.0) -> str:
    """``caption#tokens#start#end`` as in HumanML3D's texts/*.txt."""
    text = text.replace("#", " ").strip()
    return f"{text}#{tokens(text)}#{start:.1f}#{end:.1f}"


def parse_humanml3d_line(line: str) -> tuple[str, float, float]:
    """(caption, start, end) from a HumanML3D text line (start = end = 0 means the whole clip)."""
    parts = line.strip().split("#")
    cap = parts[0].strip()
    try:
        s = float(parts[2]) if len(parts) > 2 and parts[2] not in ("", "nan") else 0.0
        e = float(parts[3]) if len(parts) > 3 and parts[3] not in ("", "nan") else 0.0
    except ValueError:
        s, e = 0.0, 0.0
    return cap, s, e
