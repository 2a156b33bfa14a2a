"""Labelled robot videos of a pedestrian crossing under the paper's three test conditions.

A clip is what the paper's Unitree Go1 saw through a phone camera at robot height: a street with a pedestrian
traffic light (PTL) across the road, its light cycling DON'T WALK (red) -> WALK (green) -> clearance (the red
figure flashing at about 1 Hz), and the synced sound of the accessible signal over street ambience.

Conditions (the paper's Results section):

- ``stationary``: tripod-still camera, only a pixel of jitter.
- ``occluded``: still camera; pedestrians waiting at the kerb, passing and stopped vehicles, poles and signs
  cover the housing partly or fully for long stretches. The audio is unaffected.
- ``moving``: a quadruped's trot: bob, sway and roll at the 2-3 Hz gait frequency with footfall kicks, motion
  blur in proportion to the image motion, and a slow approach (the housing grows) with heading drift. The
  audio adds the robot's footsteps and motor whine.

Speed: a video renders faster than real time at 1920x1080, 30 fps on two cores. The street and the three
light aspects are composited once into "world" images; each frame is an integer crop (still camera) or one
``cv2.warpAffine`` (moving camera) of the world for the current aspect, hard-masked occluder sprites drawn
into their ROI, a box blur on moving clips, and a pre-computed noise plane added with one saturating add.
Encoding runs in a second thread (libx264 has its own threads and PyAV releases the GIL).

Outputs: ``NAME.mp4`` (H.264 + AAC), ``NAME.labels.csv`` (intervals ``start_s,end_s,state,condition``, split
at every state change, clearance labelled red) and ``NAME.boxes.csv`` (per-frame housing box, visible
fraction, lit-figure box). :func:`render_frames` yields the same frames and boxes without encoding.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from avtl.core.types import Condition, GroundTruthBox, Interval, LightState
from avtl.synth.timeline import CLEARANCE, RED, WALK, Phase, make_cycle

CONDITIONS: tuple[str, ...] = tuple(c.value for c in Condition)
LIGHTINGS: tuple[str, ...] = ("day", "dusk", "night")
PROFILES: tuple[str, ...] = ("au", "us")
#: Audio sample rate of the generated MP4s.
SAMPLE_RATE = 48_000

# Independent random streams per component, so changing one (say the occluders) keeps the others' draws.
(
    _STREAM_CYCLE,
    _STREAM_STREET,
    _STREAM_PTL,
    _STREAM_CAMERA,
    _STREAM_OCCLUDERS,
    _STREAM_NOISE,
    _STREAM_AUDIO,
) = range(7)


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), 7919, stream])


def _cycle_seed(seed: int) -> int:
    return int(_rng(seed, _STREAM_CYCLE).integers(0, 2**31 - 1))


# ---------------------------------------------------------------------------------------------------------
# specification and plan


@dataclass(frozen=True)
class VideoSpec:
    """What to render. ``housing_px`` is the housing height at the clip's start in a 1080-line frame (scaled
    to ``height``); ``None`` draws it from the seed (mostly 40-200 px). ``lighting=None`` draws day, dusk or
    night from the seed."""

    condition: str
    seconds: float
    seed: int
    width: int = 1920
    height: int = 1080
    fps: int = 30
    profile: str = "au"
    lighting: str | None = None
    housing_px: float | None = None

    def __post_init__(self) -> None:
        cond = str(Condition(self.condition).value) if self.condition in CONDITIONS else None
        if cond is None:
            raise ValueError(f"condition must be one of {CONDITIONS}, not {self.condition!r}")
        object.__setattr__(self, "condition", cond)
        if not self.seconds > 0:
            raise ValueError(f"seconds must be positive, not {self.seconds}")
        if self.width < 64 or self.height < 64 or self.width % 2 or self.height % 2:
            raise ValueError(f"width and height must be even and at least 64, not {self.width}x{self.height}")
        if not 1 <= self.fps <= 240:
            raise ValueError(f"fps must be within 1..240, not {self.fps}")
        # whole frames: the video, the soundtrack and the labels all end at the last frame's end
        frames = max(1, int(round(self.seconds * self.fps)))
        object.__setattr__(self, "seconds", frames / float(self.fps))
        if self.profile not in PROFILES:
            raise ValueError(f"profile must be one of {PROFILES}, not {self.profile!r}")
        if self.lighting is not None and self.lighting not in LIGHTINGS:
            raise ValueError(f"lighting must be one of {LIGHTINGS} or None, not {self.lighting!r}")

    @property
    def n_frames(self) -> int:
        return int(round(self.seconds * self.fps))

    def resolved_lighting(self) -> str:
        if self.lighting is not None:
            return self.lighting
        return str(_rng(self.seed, _STREAM_STREET).choice(LIGHTINGS, p=[0.5, 0.25, 0.25]))

    def resolved_housing_px(self) -> float:
        """Housing height (px at 1080 lines) at the clip's start."""
        if self.housing_px is not None:
            return float(self.housing_px)
        return draw_housing_px(_rng(self.seed, _STREAM_PTL))


def draw_housing_px(rng: np.random.Generator) -> float:
    """A housing height in a 1080-line frame: mostly 40-200 px (log-uniform), sometimes 15-40 or 200-300."""
    u = rng.random()
    if u < 0.1:
        return float(np.exp(rng.uniform(np.log(15), np.log(40))))
    if u < 0.92:
        return float(np.exp(rng.uniform(np.log(40), np.log(200))))
    return float(np.exp(rng.uniform(np.log(200), np.log(300))))


def light_phases(spec: VideoSpec) -> list[Phase]:
    """The clip's light cycle (deterministic in the seed)."""
    return make_cycle(spec.seconds, _cycle_seed(spec.seed))


def label_intervals(phases: list[Phase], condition: str) -> list[Interval]:
    """Ground-truth intervals: one per run of equal state (clearance counts as red, so a clearance phase
    followed by a red phase is one red interval)."""
    out: list[Interval] = []
    cond = Condition(condition)
    for p in phases:
        if out and out[-1].state == p.state and abs(out[-1].end_s - p.start_s) < 1e-9:
            out[-1] = replace(out[-1], end_s=p.end_s)
        else:
            out.append(Interval(p.start_s, p.end_s, p.state, cond))
    return out


def aspect_schedule(phases: list[Phase], times: np.ndarray, flash_hz: float, duty: float = 0.5) -> np.ndarray:
    """Aspect shown at each time: ``red`` / ``green`` / ``dark``. Clearance flashes the red figure, starting
    lit."""
    out = np.full(len(times), "red", dtype=object)
    for p in phases:
        sel = (times >= p.start_s) & (times < p.end_s)
        if p.kind == WALK:
            out[sel] = "green"
        elif p.kind == CLEARANCE:
            cyc = ((times[sel] - p.start_s) * flash_hz) % 1.0
            out[sel] = np.where(cyc < duty, "red", "dark")
        elif p.kind == RED:
            out[sel] = "red"
    return out


@dataclass
class _Occluder:
    """A pre-rendered near-field occluder: sprite, mask and a per-frame top-left position (NaN = absent)."""

    kind: str
    bgr: list[np.ndarray]  # poses
    mask: list[np.ndarray]
    x: np.ndarray  # (n_frames,) float, NaN when not in view
    y: np.ndarray
    pose: np.ndarray  # (n_frames,) int

    def active(self, i: int) -> bool:
        return not math.isnan(self.x[i])


@dataclass
class VideoPlan:
    """Everything decided before the first frame: schedule, world images, camera path, occluders, noise."""

    spec: VideoSpec
    lighting: str
    phases: list[Phase]
    aspects: np.ndarray  # (n,) object
    flash_hz: float
    housing_px: tuple[float, float]  # (start, end) in output pixels
    worlds: dict[str, np.ndarray]
    housing_world: tuple[float, float, float, float]  # xyxy in world pixels
    lit_world: dict[str, tuple[float, float, float, float] | None]
    lit_hue: dict[str, float | None]
    matrices: np.ndarray  # (n, 2, 3) float64 world -> frame
    integer_camera: bool
    blur: np.ndarray  # (n, 2) int box-blur kernel (kx, ky) in frame pixels
    smear_level: np.ndarray  # (n,) int vertical smear (world px) of the world image each frame warps from
    smeared: dict[tuple[str, int], np.ndarray]  # (aspect, level) -> world pre-blurred vertically
    occluders: list[_Occluder]
    noise: list[np.ndarray]
    gait_hz: float | None
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------------------
# the world: street background with the PTL composited in, one image per aspect


_HOUSING_M = 0.7  # real housing height (m) the street's anchors are sized for
_MOUNT_M = (2.0, 2.5)  # housing bottom above ground (scene.make_street)


def _street_for_housing(world_wh, f_world, housing_world_h, lighting, rng):
    """A street whose PTL anchor suits a housing ``housing_world_h`` px tall: the crossing distance follows
    from the pinhole model, and the camera is pitched up (horizon lower) when the housing is close and
    high."""
    from avtl.synth import scene

    ww, wh = world_wh
    best = None
    for _attempt in range(4):
        distance = float(np.clip(_HOUSING_M * f_world / housing_world_h - 0.5, 2.4, 60.0))
        rise = (
            f_world * (_MOUNT_M[1] - 0.3) / (distance + 0.5)
        )  # housing bottom above the horizon, worst case
        needed = 0.06 * wh + 1.05 * housing_world_h + rise
        horizon_frac = float(np.clip(max(rng.uniform(0.55, 0.66), needed / wh), 0.55, 0.97))
        hfov = math.degrees(2 * math.atan(ww / 2 / f_world))
        street = scene.make_street(
            ww, wh, rng, lighting, crossing_distance_m=distance, hfov_deg=hfov, horizon_frac=horizon_frac
        )
        for a in street.anchors:
            mid = (a.height_range[0] + a.height_range[1]) / 2
            misfit = abs(math.log(mid / housing_world_h)) + (0.0 if a.role == "main" else 0.05)
            inside = a.bottom_y - housing_world_h > 2 and a.bottom_y < wh - 2 and 2 < a.x < ww - 2
            if inside and (best is None or misfit < best[0]):
                best = (misfit, street, a)
        if best is not None and best[0] < 0.35:
            break
    if best is None:
        raise RuntimeError("could not place a PTL housing in the generated street")
    return best[1], best[2]


def _build_worlds(
    spec: VideoSpec, lighting: str, world_size: tuple[int, int], f_world: float, housing_world_h: float
):
    """Street + housing for each aspect, through the clip's camera (exposure, white balance, glare). The
    same device (width, hues, glow) across aspects: each aspect is drawn from an identically seeded
    generator."""
    from avtl.synth.ptl import STYLES, render_ptl
    from avtl.synth.scene import CameraModel, composite

    street_rng = _rng(spec.seed, _STREAM_STREET)
    street, anchor = _street_for_housing(world_size, f_world, housing_world_h, lighting, street_rng)
    ptl_seed = int(_rng(spec.seed, _STREAM_PTL).integers(0, 2**31 - 1))
    style = STYLES["au" if spec.profile == "au" else "na"]
    sprites = {
        a: render_ptl(a, housing_world_h, np.random.default_rng(ptl_seed), style=style, lighting=lighting)
        for a in ("red", "green", "dark")
    }
    hx0, hy0, hx1, hy1 = sprites["red"].housing_box
    # integer placement keeps the sprite crisp; the anchor gives the pole centre and the housing's lower edge
    px = int(round(anchor.x - (hx0 + hx1) / 2))
    py = int(round(anchor.bottom_y - hy1))
    camera = CameraModel(
        street_rng,
        lighting,
        world_size[0],
        world_size[1],
        glare_xy=street.sun_xy,
        noise_scale=0.0,
        n_noise_fields=1,
    )
    worlds, lit, hue = {}, {}, {}
    for a, sp in sprites.items():
        img = street.image.copy()
        composite(img, sp.bgra, px, py)
        worlds[a] = camera.apply(img)
        lit[a] = None if sp.lit_box is None else _shift_box(sp.lit_box, px, py)
        hue[a] = sp.hue
    housing = _shift_box(sprites["red"].housing_box, px, py)
    return worlds, housing, lit, hue, street, anchor


def _shift_box(b, dx, dy):
    return (float(b[0] + dx), float(b[1] + dy), float(b[2] + dx), float(b[3] + dy))


# ---------------------------------------------------------------------------------------------------------
# camera paths


def _smooth_noise(n: int, fps: float, rng: np.random.Generator, cutoff_hz: float) -> np.ndarray:
    """Zero-mean, unit-ish band-limited noise: white noise low-passed by a Gaussian of ~1/cutoff seconds."""
    pad = int(3 * fps / cutoff_hz) + 1
    x = rng.standard_normal(n + 2 * pad)
    sigma = fps / (2 * math.pi * cutoff_hz)
    k = np.exp(-0.5 * (np.arange(-pad, pad + 1) / sigma) ** 2)
    y = np.convolve(x, k / k.sum(), mode="same")[pad : pad + n]
    sd = y.std()
    return y / sd if sd > 0 else y


def _affine(
    scale: np.ndarray, roll: np.ndarray, target: np.ndarray, anchor: tuple[float, float]
) -> np.ndarray:
    """World->frame matrices putting world point ``anchor`` at frame point ``target`` (n,2)."""
    c, s = np.cos(roll) * scale, np.sin(roll) * scale
    m = np.zeros((len(scale), 2, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
    ax, ay = anchor
    m[:, 0, 2] = target[:, 0] - (c * ax - s * ay)
    m[:, 1, 2] = target[:, 1] - (s * ax + c * ay)
    return m


def _still_camera(n, fps, rng, k, target0):
    """Integer jitter of a pixel or two, changing every second or so (motors idling, wind)."""
    jitter = np.zeros((n, 2))
    hold = max(1, int(fps * rng.uniform(0.5, 1.5)))
    amp = max(1.0, 1.0 * k)
    for i in range(0, n, hold):
        jitter[i : i + hold] = np.round(rng.uniform(-amp, amp, 2))
    target = np.round(target0 + jitter)
    return target


def _gait_camera(n, fps, rng, k, target0, frame_wh):
    """A trotting quadruped: bob (pitch), sway (yaw) and roll at the gait frequency with footfall kicks at
    twice it, drifting heading and a slow approach. Returns (scale_growth, roll, target, gait_hz)."""
    gait_hz = float(rng.uniform(2.1, 2.9))
    # the stride frequency wanders a little (terrain, speed); integrate it into a phase
    freq = gait_hz * (1 + 0.03 * _smooth_noise(n, fps, rng, 0.2))
    phase = 2 * math.pi * np.cumsum(freq) / fps + rng.uniform(0, 2 * math.pi)
    bob_amp = rng.uniform(12, 24) * k
    sway_amp = rng.uniform(5, 14) * k
    roll_amp = math.radians(rng.uniform(0.6, 1.8))
    walking = np.clip(0.85 + 0.3 * _smooth_noise(n, fps, rng, 0.05), 0.5, 1.0)  # gait intensity (slowdowns)
    kick = np.maximum(0, np.sin(2 * phase + 0.7)) ** 8  # footfall impacts, two per stride in a trot
    bob = walking * (bob_amp * np.sin(phase) + 0.35 * bob_amp * kick)
    sway = walking * sway_amp * np.sin(phase + rng.uniform(0.8, 2.2))
    roll = walking * roll_amp * np.sin(phase + rng.uniform(-0.5, 0.5))
    w, h = frame_wh
    # heading drift: the robot does not walk dead straight, the housing wanders across the frame
    drift = np.stack(
        [0.07 * w * _smooth_noise(n, fps, rng, 0.04), 0.03 * h * _smooth_noise(n, fps, rng, 0.04)], axis=1
    )
    drift -= drift[0]
    base = target0 + drift
    base[:, 0] = np.clip(base[:, 0], 0.12 * w, 0.88 * w)
    base[:, 1] = np.clip(base[:, 1], 0.12 * h, 0.6 * h)
    target = base + np.stack([sway, bob], axis=1)
    # approach at a walking pace: the housing grows ~1-2 %/s (a Go1 walking slowly toward the kerb)
    growth_total = float(min(1.9, 1.0 + n / fps * rng.uniform(0.008, 0.02)))
    speed = np.clip(1 + 0.5 * _smooth_noise(n, fps, rng, 0.08), 0.1, None)
    progress = np.cumsum(speed)
    progress = (progress - progress[0]) / max(progress[-1] - progress[0], 1e-9)
    growth = growth_total**progress
    return growth, roll, target, gait_hz


# ---------------------------------------------------------------------------------------------------------
# occluder sprites (near-field, so large; drawn once per clip)


def _shade(colour, lighting: str, rng) -> tuple[float, float, float]:
    gain = {"day": rng.uniform(0.75, 1.1), "dusk": rng.uniform(0.4, 0.6), "night": rng.uniform(0.15, 0.3)}[
        lighting
    ]
    return tuple(float(min(255, c * gain)) for c in colour)


_CLOTHES = [
    (40, 40, 45),
    (120, 70, 30),
    (30, 30, 140),
    (60, 90, 60),
    (180, 180, 185),
    (25, 60, 110),
    (90, 50, 120),
    (20, 110, 200),
    (150, 120, 90),
    (70, 70, 75),
    (40, 160, 200),
    (200, 200, 60),
]
_SKIN = [(60, 90, 140), (90, 130, 180), (120, 160, 205), (45, 65, 100), (100, 145, 195)]
_CARS = [
    (200, 200, 205),
    (30, 30, 32),
    (150, 150, 155),
    (40, 40, 160),
    (140, 70, 20),
    (30, 90, 30),
    (220, 220, 225),
    (90, 90, 95),
    (20, 40, 120),
]


def _cylinder_shading(img: np.ndarray, strength: float) -> None:
    """Darken toward the left and right edges of each row's extent (round bodies)."""
    w = img.shape[1]
    xs = np.linspace(-1, 1, w, dtype=np.float32)
    prof = (1 - strength * xs**2)[None, :, None]
    img[:] = np.clip(img.astype(np.float32) * prof, 0, 255).astype(np.uint8)


def _texture(img: np.ndarray, rng, amount: float) -> None:
    h, w = img.shape[:2]
    small = rng.normal(0, amount, (max(2, h // 6), max(2, w // 6), 1)).astype(np.float32)
    tex = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)[..., None]
    img[:] = np.clip(img.astype(np.float32) + tex, 0, 255).astype(np.uint8)


def _pedestrian_sprite(h: int, rng, lighting: str) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A near pedestrian seen from knee height: three poses (stand, two walking strides)."""
    w = int(0.46 * h)
    top = _shade(_CLOTHES[int(rng.integers(len(_CLOTHES)))], lighting, rng)
    legs = _shade(_CLOTHES[int(rng.integers(len(_CLOTHES)))], lighting, rng)
    skin = _shade(_SKIN[int(rng.integers(len(_SKIN)))], lighting, rng)
    hair = _shade((20, 25, 35) if rng.random() < 0.7 else (60, 110, 160), lighting, rng)
    shoe = _shade((25, 25, 25), lighting, rng)
    bag = rng.random() < 0.4
    bag_col = _shade(_CLOTHES[int(rng.integers(len(_CLOTHES)))], lighting, rng)
    girth = rng.uniform(0.85, 1.15)
    cx = w / 2
    poses_bgr, poses_mask = [], []
    for stride in (0.0, 1.0, -1.0):
        img = np.zeros((h, w, 3), np.uint8)
        m = np.zeros((h, w), np.uint8)

        def both(fn, *a, colour, img=img, m=m):
            fn(img, *a, colour, -1, cv2.LINE_AA)
            fn(m, *a, 255, -1, cv2.LINE_AA)

        def limb(p0, p1, thick, colour, img=img, m=m):
            p0, p1 = tuple(int(v) for v in p0), tuple(int(v) for v in p1)
            t = max(2, int(thick))
            cv2.line(img, p0, p1, colour, t, cv2.LINE_AA)
            cv2.line(m, p0, p1, 255, t, cv2.LINE_AA)
            for p in (p0, p1):
                cv2.circle(img, p, t // 2, colour, -1, cv2.LINE_AA)
                cv2.circle(m, p, t // 2, 255, -1, cv2.LINE_AA)

        sw = 0.16 * h * stride
        hip_y, foot_y = 0.50 * h, 0.975 * h
        leg_t = 0.085 * h * girth
        limb((cx - 0.045 * h, hip_y), (cx - 0.05 * h + sw, foot_y), leg_t, legs)
        limb((cx + 0.045 * h, hip_y), (cx + 0.05 * h - sw, foot_y), leg_t, legs)
        for sx in (-1, 1):
            fx = cx + sx * 0.05 * h + (sw if sx < 0 else -sw)
            both(
                cv2.ellipse,
                (int(fx + 0.02 * h), int(foot_y)),
                (int(0.05 * h), int(0.018 * h)),
                0,
                0,
                360,
                colour=shoe,
            )
        sh_w = 0.135 * h * girth
        torso = np.array(
            [
                [cx - sh_w, 0.17 * h],
                [cx + sh_w, 0.17 * h],
                [cx + 0.11 * h * girth, 0.54 * h],
                [cx - 0.11 * h * girth, 0.54 * h],
            ],
            np.int32,
        )
        cv2.fillPoly(img, [torso], top, cv2.LINE_AA)
        cv2.fillPoly(m, [torso], 255, cv2.LINE_AA)
        arm_t = 0.055 * h * girth
        sa = 0.07 * h * stride
        limb((cx - sh_w, 0.19 * h), (cx - sh_w - 0.02 * h - sa, 0.47 * h), arm_t, top)
        limb((cx + sh_w, 0.19 * h), (cx + sh_w + 0.02 * h + sa, 0.47 * h), arm_t, top)
        for hx in (cx - sh_w - 0.02 * h - sa, cx + sh_w + 0.02 * h + sa):
            both(cv2.circle, (int(hx), int(0.49 * h)), int(0.025 * h), colour=skin)
        limb((cx, 0.13 * h), (cx, 0.18 * h), 0.05 * h, skin)  # neck
        both(cv2.ellipse, (int(cx), int(0.085 * h)), (int(0.048 * h), int(0.062 * h)), 0, 0, 360, colour=skin)
        both(cv2.ellipse, (int(cx), int(0.07 * h)), (int(0.05 * h), int(0.05 * h)), 0, 180, 360, colour=hair)
        if bag:
            both(
                cv2.rectangle,
                (int(cx + sh_w * 0.6), int(0.35 * h)),
                (int(cx + sh_w * 1.5), int(0.55 * h)),
                colour=bag_col,
            )
        _cylinder_shading(img, 0.45)
        _texture(img, rng, 4.0)
        poses_bgr.append(img)
        poses_mask.append(cv2.threshold(m, 127, 255, cv2.THRESH_BINARY)[1])
    return poses_bgr, poses_mask


def _vehicle_sprite(kind: str, h: int, rng, lighting: str, facing_right: bool, blur_px: int):
    """Side view of a car, van, truck or bus ``h`` px tall, with head and tail lights (lit at dusk and
    night)."""
    ratio = {
        "car": rng.uniform(2.6, 3.1),
        "van": rng.uniform(2.2, 2.6),
        "truck": rng.uniform(2.4, 3.0),
        "bus": rng.uniform(3.4, 3.9),
    }[kind]
    w = int(h * ratio)
    img = np.zeros((h, w, 3), np.uint8)
    m = np.zeros((h, w), np.uint8)
    if kind == "bus":
        body = _shade(
            [(230, 230, 230), (40, 130, 230), (180, 100, 30), (60, 60, 200)][int(rng.integers(4))],
            lighting,
            rng,
        )
    else:
        body = _shade(_CARS[int(rng.integers(len(_CARS)))], lighting, rng)
    glass = _shade((70, 60, 50), lighting, rng)
    dark = _shade((22, 22, 22), lighting, rng)
    wheel_r = int(0.17 * h if kind == "car" else 0.12 * h)
    base = h - wheel_r

    def rect(x0, y0, x1, y1, colour, radius=0):
        cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)), colour, -1, cv2.LINE_AA)
        cv2.rectangle(m, (int(x0), int(y0)), (int(x1), int(y1)), 255, -1, cv2.LINE_AA)

    if kind == "car":
        rect(0.02 * w, 0.42 * h, 0.98 * w, base + 0.05 * h, body)
        cabin = np.array(
            [[0.22 * w, 0.44 * h], [0.32 * w, 0.05 * h], [0.68 * w, 0.05 * h], [0.82 * w, 0.44 * h]], np.int32
        )
        cv2.fillPoly(img, [cabin], body, cv2.LINE_AA)
        cv2.fillPoly(m, [cabin], 255, cv2.LINE_AA)
        win = np.array(
            [[0.26 * w, 0.42 * h], [0.34 * w, 0.1 * h], [0.66 * w, 0.1 * h], [0.77 * w, 0.42 * h]], np.int32
        )
        cv2.fillPoly(img, [win], glass, cv2.LINE_AA)
        cv2.line(
            img, (int(0.5 * w), int(0.1 * h)), (int(0.5 * w), int(0.42 * h)), body, max(2, int(0.03 * h))
        )
    elif kind == "van":
        rect(0.02 * w, 0.05 * h, 0.98 * w, base + 0.05 * h, body)
        rect(0.72 * w, 0.12 * h, 0.95 * w, 0.45 * h, glass)
    elif kind == "truck":
        rect(0.0, 0.0, 0.72 * w, base, _shade((200, 200, 200), lighting, rng))
        rect(0.74 * w, 0.25 * h, 0.99 * w, base + 0.05 * h, body)
        rect(0.80 * w, 0.3 * h, 0.96 * w, 0.55 * h, glass)
    else:  # bus
        rect(0.0, 0.02 * h, 1.0 * w, base + 0.05 * h, body)
        n_win = int(rng.integers(5, 8))
        for j in range(n_win):
            x0 = 0.04 * w + j * 0.92 * w / n_win
            rect(x0, 0.15 * h, x0 + 0.92 * w / n_win - 0.015 * w, 0.55 * h, glass)
        rect(0.0, 0.7 * h, w, 0.74 * h, dark)
    for wx in (0.2, 0.8) if kind != "bus" else (0.15, 0.72):
        c = (int(wx * w), int(base))
        cv2.circle(img, c, wheel_r, dark, -1, cv2.LINE_AA)
        cv2.circle(m, c, wheel_r, 255, -1, cv2.LINE_AA)
        cv2.circle(img, c, int(wheel_r * 0.45), _shade((120, 120, 125), lighting, rng), -1, cv2.LINE_AA)
    lit = lighting != "day"
    tail = (30, 30, 255) if lit else _shade((40, 40, 170), lighting, rng)
    head = (235, 245, 255) if lit else _shade((200, 200, 200), lighting, rng)
    ly = int(0.5 * h)
    cv2.rectangle(img, (0, ly), (max(2, int(0.025 * w)), ly + int(0.09 * h)), tail, -1)
    cv2.rectangle(img, (w - max(2, int(0.025 * w)), ly), (w - 1, ly + int(0.08 * h)), head, -1)
    _texture(img, rng, 3.0)
    if not facing_right:
        img, m = img[:, ::-1].copy(), m[:, ::-1].copy()
    if blur_px > 1:  # moving vehicles smear along their motion
        img = cv2.blur(img, (blur_px, 1))
        m = cv2.blur(m, (blur_px, 1))
    return [img], [cv2.threshold(m, 127, 255, cv2.THRESH_BINARY)[1]]


def _pole_sprite(frame_h: int, width: int, rng, lighting: str, sign: bool):
    """A near-field pole, optionally carrying a sign board, standing taller than the frame."""
    h = int(frame_h * (1.6 if sign else 1.05))
    sign_w = int(width * rng.uniform(3.0, 6.0)) if sign else width
    w = max(width, sign_w)
    img = np.zeros((h, w, 3), np.uint8)
    m = np.zeros((h, w), np.uint8)
    metal = _shade(
        [(150, 150, 150), (60, 90, 60), (90, 90, 95), (40, 40, 40)][int(rng.integers(4))], lighting, rng
    )
    x0 = (w - width) // 2
    img[:, x0 : x0 + width] = metal
    m[:, x0 : x0 + width] = 255
    xs = np.linspace(-1, 1, width, dtype=np.float32)
    prof = np.clip(1.25 - 0.9 * xs**2 + 0.35 * np.exp(-((xs + 0.35) ** 2) / 0.02), 0.2, 1.6)
    img[:, x0 : x0 + width] = np.clip(img[:, x0 : x0 + width] * prof[None, :, None], 0, 255).astype(np.uint8)
    if sign:
        sy0 = int(rng.uniform(0.05, 0.35) * h)
        sh = int(sign_w * rng.uniform(0.8, 1.4))
        face = _shade(
            [(245, 245, 245), (160, 90, 20), (40, 40, 200), (30, 150, 30)][int(rng.integers(4))],
            lighting,
            rng,
        )
        img[sy0 : sy0 + sh] = face
        m[sy0 : sy0 + sh] = 255
        border = max(2, sign_w // 25)
        cv2.rectangle(
            img,
            (border, sy0 + border),
            (w - border, sy0 + sh - border),
            _shade((30, 30, 30), lighting, rng),
            border,
        )
        for j in range(int(rng.integers(2, 5))):  # lines of "text"
            ty = sy0 + int(sh * (0.2 + 0.18 * j))
            cv2.rectangle(
                img,
                (int(0.15 * w), ty),
                (int(rng.uniform(0.5, 0.85) * w), ty + max(2, sh // 14)),
                _shade((30, 30, 30), lighting, rng),
                -1,
            )
    _texture(img, rng, 3.0)
    return [img], [m]


def _plan_occluders(
    spec: VideoSpec, lighting: str, housing_frame: tuple[float, float, float, float], rng: np.random.Generator
) -> list[_Occluder]:
    """Occluders for an ``occluded`` clip: maybe a static pole or sign partly over the housing, then a chain
    of events (pedestrians waiting at the kerb, passing walkers, stopped and passing vehicles) that keep the
    housing covered, partly or fully, most of the time."""
    n, fps, W, H = spec.n_frames, spec.fps, spec.width, spec.height
    hx0, hy0, hx1, hy1 = housing_frame
    hcx, hw, hh = (hx0 + hx1) / 2, hx1 - hx0, hy1 - hy0
    out: list[_Occluder] = []

    if rng.random() < 0.55:  # a pole or sign the robot was parked behind
        sign = rng.random() < 0.4
        pole_w = int(max(6, rng.uniform(0.25, 0.6) * hw if not sign else rng.uniform(0.03, 0.05) * W))
        bgr, mask = _pole_sprite(H, pole_w, rng, lighting, sign)
        sw = bgr[0].shape[1]
        cover = rng.uniform(0.2, 0.6)
        side = 1 if rng.random() < 0.5 else -1
        if not sign:  # the pole's edge inside the housing so that ``cover`` of its width is hidden
            x = hx1 - cover * hw if side > 0 else hx0 + cover * hw - sw
            ys = -0.03 * H
        else:  # the board's top edge across the housing: its lower part is hidden
            rows = np.nonzero(mask[0][:, min(sw - 1, sw // 2 + sw // 3)])[0]
            board_top = int(rows[0]) if len(rows) else 0
            ys = hy0 + rng.uniform(0.35, 0.75) * hh - board_top
            x = hcx - sw / 2 + side * rng.uniform(0.2, 0.5) * sw
        out.append(
            _Occluder(
                "sign" if sign else "pole",
                bgr,
                mask,
                np.full(n, float(x)),
                np.full(n, float(ys)),
                np.zeros(n, int),
            )
        )

    times = np.arange(n) / fps
    hbox = tuple(int(round(v)) for v in housing_frame)
    # Events are chained so that the next occluder arrives about when the last one leaves the housing, with
    # an occasional clear stretch: the housing is covered, partly or fully, most of the time. Each event's
    # cover window is measured on its own sprite and path, not guessed.
    cursor = -rng.uniform(0.0, 3.0)  # an event may already be under way when the clip starts
    misses = 0
    covered_since = cursor
    while cursor < spec.seconds and misses < 20:
        kind = str(
            rng.choice(["wait_ped", "stop_vehicle", "pass_ped", "pass_vehicle"], p=[0.35, 0.25, 0.2, 0.2])
        )
        ev = _occlusion_event(kind, spec, lighting, housing_frame, rng)
        window = _cover_window(ev, hbox, fps)
        if window is None:
            misses += 1
            continue
        # a clear stretch now and then, and always after ~7 s of continuous cover
        if rng.random() < 0.35 or cursor - covered_since > 7.0:
            clear = rng.uniform(1.5, 4.0)
            covered_since = cursor + clear
        else:
            clear = rng.uniform(-0.6, 0.3)
        t0 = cursor + clear - window[0]
        sel = (times >= t0 + ev["keys_t"][0]) & (times <= t0 + ev["keys_t"][-1])
        if sel.any():
            xs = np.full(n, np.nan)
            ys = np.full(n, np.nan)
            pose = np.zeros(n, int)
            xs[sel] = ev["x_of"](times[sel] - t0)
            ys[sel] = ev["y_of"](times[sel] - t0)
            pose[sel] = ev["pose_of"](times[sel] - t0)
            out.append(_Occluder(kind, ev["bgr"], ev["mask"], xs, ys, pose))
        cursor = t0 + window[1]
    return out


def _cover_window(ev: dict, hbox: tuple[int, int, int, int], fps: float) -> tuple[float, float] | None:
    """First and last time (relative to the event's start) at which the occluder hides >= 25 % of the
    housing."""
    bx0, by0, bx1, by1 = hbox
    area = max(1, (bx1 - bx0) * (by1 - by0))
    t = np.arange(ev["keys_t"][0], ev["keys_t"][-1], 2.0 / fps)
    if len(t) == 0:
        return None
    xs, ys, poses = ev["x_of"](t), ev["y_of"](t), ev["pose_of"](t)
    hit = np.zeros(len(t), bool)
    for j in range(len(t)):
        mask = ev["mask"][int(poses[j])]
        x, y = int(round(xs[j])), int(round(ys[j]))
        h, w = mask.shape
        ix0, iy0, ix1, iy1 = max(x, bx0), max(y, by0), min(x + w, bx1), min(y + h, by1)
        if ix1 > ix0 and iy1 > iy0:
            hit[j] = np.count_nonzero(mask[iy0 - y : iy1 - y, ix0 - x : ix1 - x]) >= 0.25 * area
    if not hit.any():
        return None
    idx = np.nonzero(hit)[0]
    return float(t[idx[0]]), float(t[idx[-1]])


def _occlusion_event(kind: str, spec: VideoSpec, lighting: str, housing_frame, rng) -> dict:
    """One occluder's path relative to its own start (t=0): keyframe times, x(t)/y(t)/pose(t) functions and
    the
    window ``cover`` in which it is over the housing."""
    W, H = spec.width, spec.height
    hx0, hy0, hx1, hy1 = housing_frame
    hcx = (hx0 + hx1) / 2
    left_to_right = rng.random() < 0.5
    if kind in ("wait_ped", "pass_ped"):
        ph = int(H * rng.uniform(1.0, 1.5))
        bgr, mask = _pedestrian_sprite(ph, rng, lighting)
        pw = bgr[0].shape[1]
        # head above the housing mostly; a child or a far walker only reaches part of it
        # the housing level on the walker: torso mostly, sometimes only the shoulders or head (partial cover)
        hcy = (hy0 + hy1) / 2
        top = hcy - ph * (rng.uniform(0.2, 0.5) if rng.random() < 0.75 else rng.uniform(0.03, 0.2))
        speed = 0.55 * H * rng.uniform(0.8, 1.3)  # px/s of a walker a few metres away
        start_x, end_x = (-pw, W) if left_to_right else (W, -pw)
        over_x = hcx - pw / 2  # the walker's left edge when centred on the housing
        if kind == "wait_ped":
            # centred on the housing, or standing so that only an arm or a shoulder is in the way
            off = (
                rng.uniform(-0.2, 0.2)
                if rng.random() < 0.65
                else rng.choice([-1, 1]) * rng.uniform(0.3, 0.45)
            )
            stop_x = over_x + off * pw
            dwell = rng.uniform(3.0, 9.0)
            t_in = abs(stop_x - start_x) / speed
            exit_x = end_x if rng.random() < 0.6 else start_x
            t_out = abs(exit_x - stop_x) / speed
            keys_t = [0.0, t_in, t_in + dwell, t_in + dwell + t_out]
            keys_x = [start_x, stop_x, stop_x, exit_x]
            edge = 0.5 * pw / speed
            cover = (max(0.0, t_in - edge), t_in + dwell + edge)
        else:
            dur = abs(end_x - start_x) / speed
            keys_t, keys_x = [0.0, dur], [start_x, end_x]
            t_c = abs(over_x - start_x) / speed
            cover = (t_c - 0.5 * pw / speed, t_c + 0.5 * pw / speed)
        bob_hz = rng.uniform(1.7, 2.1)

        def x_of(t, kt=keys_t, kx=keys_x):
            return np.interp(t, kt, kx)

        def y_of(t):
            return top + 0.008 * ph * np.sin(2 * math.pi * bob_hz * t)

        def pose_of(t, kt=keys_t, kx=keys_x):
            v = np.abs(np.interp(t + 0.02, kt, kx) - np.interp(t - 0.02, kt, kx))
            stride = (np.floor(t * bob_hz * 2).astype(int) % 2) + 1
            return np.where(v > 1e-3, stride, 0)

        return dict(bgr=bgr, mask=mask, keys_t=keys_t, x_of=x_of, y_of=y_of, pose_of=pose_of, cover=cover)

    vkind = str(rng.choice(["car", "van", "truck", "bus"], p=[0.45, 0.2, 0.15, 0.2]))
    # a vehicle a few metres away: the housing's level falls somewhere on its side (cabin, body or roof line)
    vh = int(H * (rng.uniform(0.25, 0.55) if vkind in ("car", "van") else rng.uniform(0.4, 0.8)))
    top = (hy0 + hy1) / 2 - vh * (rng.uniform(0.1, 0.6) if vkind == "car" else rng.uniform(0.05, 0.7))
    stop = kind == "stop_vehicle"
    speed = H * (rng.uniform(0.8, 1.5) if not stop else rng.uniform(0.6, 1.0))
    blur_px = 1 if stop else int(min(40, speed / spec.fps * 0.5))
    bgr, mask = _vehicle_sprite(vkind, vh, rng, lighting, left_to_right, blur_px)
    vw = bgr[0].shape[1]
    start_x, end_x = (-vw, W) if left_to_right else (W, -vw)
    if stop:
        stop_x = hcx - vw / 2 + rng.uniform(-0.35, 0.35) * vw
        dwell = rng.uniform(3.0, 8.0)
        t_in = 2 * abs(stop_x - start_x) / speed  # decelerating: twice as long as at constant speed
        t_out = 2 * abs(end_x - stop_x) / speed
        keys_t = [0.0, t_in, t_in + dwell, t_in + dwell + t_out]

        def x_of(t):
            u_in = np.clip(t / t_in, 0, 1)
            u_out = np.clip((t - t_in - dwell) / t_out, 0, 1)
            x = start_x + (stop_x - start_x) * (1 - (1 - u_in) ** 2)
            return np.where(t < t_in + dwell, x, stop_x + (end_x - stop_x) * u_out**2)

        cover = (0.8 * t_in, t_in + dwell + 0.3 * t_out)
    else:
        dur = abs(end_x - start_x) / speed
        keys_t = [0.0, dur]

        def x_of(t):
            return np.interp(t, keys_t, [start_x, end_x])

        cover = (0.5 * dur - 0.5 * vw / speed, 0.5 * dur + 0.5 * vw / speed)

    def y_of(t):
        return np.full(np.shape(t), float(top))

    def pose_of(t):
        return np.zeros(np.shape(t), int)

    return dict(bgr=bgr, mask=mask, keys_t=keys_t, x_of=x_of, y_of=y_of, pose_of=pose_of, cover=cover)


def _draw_occluders(
    frame: np.ndarray, occluders: list[_Occluder], i: int, housing: tuple[int, int, int, int] | None
) -> float:
    """Draw the active occluders of frame ``i``; return the covered fraction of the housing box (in frame)."""
    covered = None
    if housing is not None:
        bx0, by0, bx1, by1 = housing
        covered = np.zeros((max(by1 - by0, 0), max(bx1 - bx0, 0)), bool)
    H, W = frame.shape[:2]
    for oc in occluders:
        if not oc.active(i):
            continue
        bgr, mask = oc.bgr[oc.pose[i]], oc.mask[oc.pose[i]]
        x, y = int(round(oc.x[i])), int(round(oc.y[i]))
        h, w = mask.shape
        x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
        if x1 <= x0 or y1 <= y0:
            continue
        cv2.copyTo(
            bgr[y0 - y : y1 - y, x0 - x : x1 - x], mask[y0 - y : y1 - y, x0 - x : x1 - x], frame[y0:y1, x0:x1]
        )
        if covered is not None and covered.size:
            ix0, iy0, ix1, iy1 = max(x0, bx0), max(y0, by0), min(x1, bx1), min(y1, by1)
            if ix1 > ix0 and iy1 > iy0:
                covered[iy0 - by0 : iy1 - by0, ix0 - bx0 : ix1 - bx0] |= (
                    mask[iy0 - y : iy1 - y, ix0 - x : ix1 - x] > 0
                )
    if covered is None or covered.size == 0:
        return 0.0
    return float(covered.mean())


# ---------------------------------------------------------------------------------------------------------
# planning


_NOISE_SIGMA = {"day": 2.5, "dusk": 4.5, "night": 7.0}  # as scene.CameraModel
_EXPOSURE_S = {"day": (1 / 250, 1 / 100), "dusk": (1 / 90, 1 / 50), "night": (1 / 45, 1 / 30)}
_NOISE_PLANES = 4
_SMEAR_LEVELS = (1, 2, 3, 4, 6, 8, 11, 15)
_NOISE_PAD = 16


def plan_video(spec: VideoSpec) -> VideoPlan:
    """Decide everything about a clip (deterministic in ``spec``): schedule, world, camera, occluders and
    noise."""
    n, fps, W, H = spec.n_frames, spec.fps, spec.width, spec.height
    k = H / 1080.0
    lighting = spec.resolved_lighting()
    phases = light_phases(spec)
    cam_rng = _rng(spec.seed, _STREAM_CAMERA)
    flash_hz = float(cam_rng.uniform(0.9, 1.15))
    times = np.arange(n) / fps
    aspects = aspect_schedule(phases, times, flash_hz)
    h0 = max(6.0, spec.resolved_housing_px() * k)  # output px at the start
    moving = spec.condition == Condition.MOVING.value
    hfov = float(cam_rng.uniform(62.0, 75.0))  # a phone's main camera, landscape

    # where the housing sits in the frame: above the horizon, away from the edges
    target0 = np.array([W * (0.5 + cam_rng.uniform(-0.28, 0.28)), H * cam_rng.uniform(0.2, 0.42)])
    target0[1] = max(target0[1], 0.8 * h0 + 0.03 * H)
    target0[1] = min(target0[1], H * 0.62 - 0.5 * h0)

    if moving:
        growth, roll, target, gait_hz = _gait_camera(n, fps, cam_rng, k, target0, (W, H))
        g_end = float(growth[-1])
        # world drawn at the geometric middle of the zoom so the output is never up- or down-scaled by more
        # than sqrt(growth) (keeps the housing sharp at both ends)
        s0 = 1 / math.sqrt(g_end)
        scale = s0 * growth
        world_h_housing = h0 / s0
        margin = 1.12
        ww = int(math.ceil(W / s0 * margin)) + 2 * int(0.1 * W / s0)
        wh = int(math.ceil(H / s0 * margin)) + 2 * int(0.12 * H / s0)
    else:
        scale = np.ones(n)
        roll = np.zeros(n)
        target = _still_camera(n, fps, cam_rng, k, target0)
        gait_hz = None
        world_h_housing = h0
        ww, wh = W + 2 * _still_margin(W), H + 2 * _still_margin(H)
    ww += ww % 2
    wh += wh % 2
    f_world = W / 2 / math.tan(math.radians(hfov) / 2) / float(scale[0])
    worlds, housing_w, lit_w, hue, street, pole = _build_worlds(
        spec, lighting, (ww, wh), f_world, world_h_housing
    )
    anchor = ((housing_w[0] + housing_w[2]) / 2, (housing_w[1] + housing_w[3]) / 2)
    if moving:
        target = _smooth_fit(target, scale, roll, anchor, (ww, wh), (W, H), fps)
    target = _fit_targets(target, scale, roll, anchor, (ww, wh), (W, H))
    if not moving:  # integer crops: the translation must be whole pixels
        tx = np.round(target[:, 0] - anchor[0])
        ty = np.round(target[:, 1] - anchor[1])
        target = np.stack([tx + anchor[0], ty + anchor[1]], axis=1)
    matrices = _affine(scale, roll, target, anchor)

    blur = np.ones((n, 2), int)
    if moving and n > 1:
        expo = float(cam_rng.uniform(*_EXPOSURE_S[lighting]))
        pts = np.einsum("nij,j->ni", matrices, np.array([anchor[0], anchor[1], 1.0]))
        vel = np.gradient(pts, axis=0) * fps  # px/s of the image content near the housing
        # rotation smears too: roll rate times the distance to the frame centre (a typical point)
        roll_v = np.abs(np.gradient(roll)) * fps * 0.25 * H
        blur[:, 0] = np.maximum(1, np.round(np.abs(vel[:, 0]) * expo + 0.5 * roll_v * expo)).astype(int)
        blur[:, 1] = np.maximum(1, np.round(np.abs(vel[:, 1]) * expo + 0.5 * roll_v * expo)).astype(int)

    housing_frame0 = _transform_box(matrices[0], housing_w)
    occluders = []
    if spec.condition == Condition.OCCLUDED.value:
        occluders = _plan_occluders(spec, lighting, housing_frame0, _rng(spec.seed, _STREAM_OCCLUDERS))

    nrng = _rng(spec.seed, _STREAM_NOISE)
    sigma = _NOISE_SIGMA[lighting] * float(nrng.uniform(0.6, 1.2))
    offset = int(round(2 * sigma))
    noise = [
        np.clip(nrng.normal(offset, sigma, (H + _NOISE_PAD, W + _NOISE_PAD, 3)), 0, 2 * offset).astype(
            np.uint8
        )
        for _ in range(_NOISE_PLANES)
    ]
    for a in worlds:  # the noise planes add ``offset`` on average: take it off the world once
        cv2.subtract(worlds[a], (offset, offset, offset, 0), dst=worlds[a])
    # The bob makes the vertical smear the big one, and a vertical box filter is the slow pass over a frame:
    # warp from worlds pre-blurred at a few smear lengths instead, and blur only horizontally per frame.
    smear_level = np.ones(n, int)
    smeared: dict[tuple[str, int], np.ndarray] = {}
    if moving:
        levels = np.array(_SMEAR_LEVELS)
        wanted = blur[:, 1] / scale  # frame px -> world px
        smear_level = levels[np.argmin(np.abs(wanted[:, None] - levels[None, :]), axis=1)]
        for a, level in sorted({(str(a), int(v)) for a, v in zip(aspects, smear_level, strict=True)}):
            if level > 1:
                smeared[(a, level)] = cv2.blur(worlds[a], (1, level))
    hs = [h0, h0 * float(scale[-1] / scale[0])]
    return VideoPlan(
        spec=spec,
        lighting=lighting,
        phases=phases,
        aspects=aspects,
        flash_hz=flash_hz,
        housing_px=(float(hs[0]), float(hs[1])),
        worlds=worlds,
        housing_world=housing_w,
        lit_world=lit_w,
        lit_hue=hue,
        matrices=matrices,
        integer_camera=not moving,
        blur=blur,
        smear_level=smear_level,
        smeared=smeared,
        occluders=occluders,
        noise=noise,
        gait_hz=gait_hz,
        extra={
            "world_size": (ww, wh),
            "hfov_deg": hfov,
            "crossing_distance_m": street.far_kerb_distance_m,
            "pole_distance_m": pole.distance_m,
            "pole_role": pole.role,
            "horizon_y": street.horizon_y,
        },
    )


def _still_margin(size: int) -> int:
    return int(0.1 * size) // 2 * 2


def _smooth_fit(target, scale, roll, anchor, world_wh, frame_wh, fps):
    """Keep the frame inside the world by steering the whole path slowly (over ~a second) rather than
    clamping frame by frame, which would flatten the gait bob at the world's edges."""
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d, minimum_filter1d

    corr = _fit_targets(target, scale, roll, anchor, world_wh, frame_wh) - target
    size = max(3, int(1.2 * fps))
    push_up = maximum_filter1d(np.maximum(corr, 0), size=size, axis=0, mode="nearest")
    push_down = minimum_filter1d(np.minimum(corr, 0), size=size, axis=0, mode="nearest")
    steer = gaussian_filter1d(push_up + push_down, sigma=0.3 * fps, axis=0, mode="nearest")
    return target + steer


def _fit_targets(target, scale, roll, anchor, world_wh, frame_wh):
    """Shift the housing's frame position where needed so the frame never looks past the world's edges."""
    ww, wh = world_wh
    W, H = frame_wh
    out = target.copy()
    # frame centre in world coords = anchor + R^-1 (centre - target) / s; keep it where the half-footprint
    # fits
    for i in range(len(target)):
        s, th = scale[i], roll[i]
        c, sn = math.cos(th), math.sin(th)
        half_w = (abs(c) * W + abs(sn) * H) / (2 * s) + 2
        half_h = (abs(sn) * W + abs(c) * H) / (2 * s) + 2
        d = np.array([W / 2, H / 2]) - out[i]
        cw = anchor[0] + (c * d[0] + sn * d[1]) / s
        ch = anchor[1] + (-sn * d[0] + c * d[1]) / s
        cw2 = min(max(cw, half_w), ww - half_w)
        ch2 = min(max(ch, half_h), wh - half_h)
        if cw2 != cw or ch2 != ch:
            dw, dh = cw2 - cw, ch2 - ch
            # moving the frame centre by (dw, dh) in the world moves the housing by -(R s)(dw, dh) in the
            # frame
            out[i, 0] -= s * (c * dw - sn * dh)
            out[i, 1] -= s * (sn * dw + c * dh)
    return out


def _transform_box(m: np.ndarray, box) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = box
    pts = np.array([[x0, y0, 1], [x1, y0, 1], [x0, y1, 1], [x1, y1, 1]], float) @ m.T
    return float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max())


def _clip_box(box, W, H):
    x0, y0, x1, y1 = box
    return max(0.0, x0), max(0.0, y0), min(float(W), x1), min(float(H), y1)


# ---------------------------------------------------------------------------------------------------------
# frames


def render_frames(
    spec: VideoSpec, plan: VideoPlan | None = None
) -> Iterator[tuple[np.ndarray, GroundTruthBox | None]]:
    """Yield ``(bgr_uint8, ground_truth)`` for every frame of the clip, without encoding.

    The ground truth's ``xyxy`` is the housing box clipped to the frame (None when the housing is entirely out
    of view), ``visible`` the fraction of the housing's area in view and not covered, and ``lit_xyxy`` the lit
    figure's box (None on dark clearance frames). ``extra`` holds ``aspect``, ``state`` and ``phase``.
    """
    plan = plan or plan_video(spec)
    W, H, n, fps = spec.width, spec.height, spec.n_frames, spec.fps
    phase_kinds = _phase_kind_per_frame(plan.phases, np.arange(n) / fps)
    for i in range(n):
        m = plan.matrices[i]
        aspect = plan.aspects[i]
        world = plan.smeared.get((aspect, int(plan.smear_level[i])), plan.worlds[aspect])
        frame = np.empty((H, W, 3), np.uint8)
        if plan.integer_camera:
            x0, y0 = int(round(-m[0, 2])), int(round(-m[1, 2]))
            np.copyto(frame, world[y0 : y0 + H, x0 : x0 + W])
        else:
            cv2.warpAffine(
                world, m, (W, H), dst=frame, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
        hb = _transform_box(m, plan.housing_world)
        hb_c = _clip_box(hb, W, H)
        in_view = hb_c[2] > hb_c[0] and hb_c[3] > hb_c[1]
        box_area = max((hb[2] - hb[0]) * (hb[3] - hb[1]), 1e-9)
        area_frac = ((hb_c[2] - hb_c[0]) * (hb_c[3] - hb_c[1]) / box_area) if in_view else 0.0
        hb_int = tuple(int(round(v)) for v in hb_c) if in_view else None
        covered = _draw_occluders(frame, plan.occluders, i, hb_int) if plan.occluders else 0.0
        kx = int(plan.blur[i, 0])
        if kx > 1:  # the vertical part came with the pre-smeared world
            cv2.blur(frame, (kx, 1), dst=frame)
        noise = plan.noise[i % len(plan.noise)]
        ox, oy = (i * 7) % _NOISE_PAD, (i * 5 + i // len(plan.noise)) % _NOISE_PAD
        cv2.add(frame, noise[oy : oy + H, ox : ox + W], dst=frame)
        gt = None
        if in_view:
            lit = plan.lit_world[aspect]
            lit_box = None
            if lit is not None:
                lb = _clip_box(_transform_box(m, lit), W, H)
                lit_box = lb if lb[2] > lb[0] and lb[3] > lb[1] else None
            state = LightState.GREEN if phase_kinds[i] == WALK else LightState.RED
            gt = GroundTruthBox(
                frame_index=i,
                time_s=i / fps,
                xyxy=tuple(round(v, 2) for v in hb_c),
                visible=round(float(area_frac * (1.0 - covered)), 4),
                lit_xyxy=None if lit_box is None else tuple(round(v, 2) for v in lit_box),
                extra={"aspect": str(aspect), "state": state.value, "phase": phase_kinds[i]},
            )
        yield frame, gt


def _phase_kind_per_frame(phases: list[Phase], times: np.ndarray) -> list[str]:
    out = [RED] * len(times)
    for p in phases:
        for j in np.nonzero((times >= p.start_s) & (times < p.end_s))[0]:
            out[j] = p.kind
    return out


# ---------------------------------------------------------------------------------------------------------
# writing a clip


@dataclass(frozen=True)
class VideoResult:
    """What :func:`generate_video` wrote, with the numbers a caller may want to log."""

    video_path: Path
    labels_path: Path
    boxes_path: Path
    preview_path: Path | None
    condition: str
    seconds: float
    seed: int
    width: int
    height: int
    fps: int
    n_frames: int
    profile: str
    lighting: str
    sample_rate: int
    housing_px: tuple[float, float]
    intervals: list[Interval]
    mean_visible: float
    wall_s: float

    @property
    def realtime_factor(self) -> float:
        """Seconds of video made per second of wall time."""
        return self.seconds / self.wall_s if self.wall_s > 0 else float("inf")

    @property
    def render_fps(self) -> float:
        return self.n_frames / self.wall_s if self.wall_s > 0 else float("inf")

    def summary(self) -> str:
        states = {}
        for iv in self.intervals:
            states[iv.state.value] = states.get(iv.state.value, 0.0) + iv.end_s - iv.start_s
        parts = ", ".join(f"{k} {v:.1f}s" for k, v in sorted(states.items()))
        return (
            f"{self.video_path.name}: {self.condition}, {self.seconds:g}s "
            f"{self.width}x{self.height}@{self.fps}, {self.lighting}, profile {self.profile}, "
            f"housing {self.housing_px[0]:.0f}->{self.housing_px[1]:.0f}px, "
            f"{len(self.intervals)} intervals ({parts}), mean visible {self.mean_visible:.2f}; "
            f"made in {self.wall_s:.1f}s ({self.render_fps:.1f} fps, {self.realtime_factor:.2f}x real time)"
        )


def output_paths(out_path: str | Path) -> tuple[Path, Path, Path, Path]:
    """``NAME.mp4``, ``NAME.labels.csv``, ``NAME.boxes.csv``, ``NAME.preview.png`` for an MP4 path."""
    p = Path(out_path)
    if p.suffix.lower() != ".mp4":
        raise ValueError(f"{p}: the video path must end in .mp4")
    stem = p.with_suffix("")
    return p, Path(f"{stem}.labels.csv"), Path(f"{stem}.boxes.csv"), Path(f"{stem}.preview.png")


def crossing_audio(spec: VideoSpec, phases: list[Phase], sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """The clip's soundtrack: the accessible signal following ``phases`` over street ambience (plus the
    robot's own footsteps and motor whine when moving). Occlusion does not change the sound."""
    from avtl.synth.audio import crossing_track

    audio_condition = spec.condition  # the audio model knows the robot conditions (distance, robot noise)
    audio_seed = int(_rng(spec.seed, _STREAM_AUDIO).integers(0, 2**31 - 1))
    track = crossing_track(
        phases, spec.seconds, sample_rate, audio_seed, profile=spec.profile, condition=audio_condition
    )
    track = np.asarray(track, np.float32).reshape(-1)
    n = int(round(spec.seconds * sample_rate))
    if len(track) < n:
        track = np.pad(track, (0, n - len(track)))
    return track[:n]


def generate_video(
    out_path: str | Path,
    condition: str,
    seconds: float,
    seed: int,
    width: int = 1920,
    height: int = 1080,
    fps: int = 30,
    profile: str = "au",
    lighting: str | None = None,
    housing_px: float | None = None,
    preview: bool = False,
    crf: int = 25,
    preset: str = "ultrafast",
    on_frame: Callable[[int], None] | None = None,
) -> VideoResult:
    """Render and write one labelled clip: ``NAME.mp4`` (H.264 + AAC at 48 kHz), ``NAME.labels.csv`` and
    ``NAME.boxes.csv`` (and ``NAME.preview.png`` with ``preview=True``).

    ``on_frame(i)`` is called after each frame is handed to the encoder (progress bars). ``preset`` and
    ``crf`` are libx264's; ``ultrafast`` keeps generation faster than real time on two cores.
    """
    from avtl.datasets.labelled_video import write_boxes, write_labels
    from avtl.media import VideoWriter

    t_start = time.perf_counter()
    spec = VideoSpec(condition, seconds, seed, width, height, fps, profile, lighting, housing_px)
    video_path, labels_path, boxes_path, preview_path = output_paths(out_path)
    video_path.parent.mkdir(parents=True, exist_ok=True)
    # the soundtrack is synthesised while the world is built (both release the GIL for most of their work)
    audio_box: dict = {}

    def synthesise() -> None:
        try:
            audio_box["samples"] = crossing_audio(spec, light_phases(spec))
        except BaseException as exc:
            audio_box["error"] = exc

    audio_thread = threading.Thread(target=synthesise, name="avtl-audio", daemon=True)
    audio_thread.start()
    plan = plan_video(spec)
    audio_thread.join()
    if "error" in audio_box:
        raise audio_box["error"]
    audio = audio_box["samples"]
    spf = SAMPLE_RATE / fps

    jobs: queue.Queue = queue.Queue(maxsize=6)
    failure: list[BaseException] = []

    writer = VideoWriter(video_path, width, height, fps=fps, sample_rate=SAMPLE_RATE, crf=crf, preset=preset)

    def encode() -> None:
        try:
            while True:
                job = jobs.get()
                if job is None:
                    return
                frame, a0, a1 = job
                writer.write_frame(frame)
                writer.write_audio(audio[a0:a1])
        except BaseException as exc:  # surfaced in the caller's thread
            failure.append(exc)
            while jobs.get() is not None:
                pass

    encoder = threading.Thread(target=encode, name="avtl-encode", daemon=True)
    encoder.start()
    boxes: list[GroundTruthBox] = []
    samples_for_preview = set(_preview_indices(plan)) if preview else set()
    captured: list[tuple[np.ndarray, GroundTruthBox | None]] = []
    try:
        for i, (frame, gt) in enumerate(render_frames(spec, plan)):
            if failure:
                break
            a0, a1 = int(round(i * spf)), int(round((i + 1) * spf))
            if i == spec.n_frames - 1:
                a1 = len(audio)
            jobs.put((frame, a0, a1))
            if gt is not None:
                boxes.append(gt)
            if i in samples_for_preview:
                captured.append((frame.copy(), gt))
            if on_frame is not None:
                on_frame(i)
    except BaseException:
        jobs.put(None)
        encoder.join()
        writer.close()
        video_path.unlink(missing_ok=True)  # no half-written clip that looks like a finished one
        raise
    jobs.put(None)
    encoder.join()
    writer.close()
    if failure:
        video_path.unlink(missing_ok=True)
        raise failure[0]

    intervals = label_intervals(plan.phases, spec.condition)
    write_labels(labels_path, intervals)
    write_boxes(boxes_path, boxes, n_frames=spec.n_frames, fps=fps)
    written_preview = None
    mean_visible = float(np.mean([b.visible for b in boxes])) if boxes else 0.0
    if preview:
        written_preview = write_preview_sheet(
            preview_path, spec, plan, captured, audio, SAMPLE_RATE, intervals, boxes
        )
    return VideoResult(
        video_path=video_path,
        labels_path=labels_path,
        boxes_path=boxes_path,
        preview_path=written_preview,
        condition=spec.condition,
        seconds=spec.seconds,
        seed=int(seed),
        width=width,
        height=height,
        fps=fps,
        n_frames=spec.n_frames,
        profile=profile,
        lighting=plan.lighting,
        sample_rate=SAMPLE_RATE,
        housing_px=plan.housing_px,
        intervals=intervals,
        mean_visible=mean_visible,
        wall_s=time.perf_counter() - t_start,
    )


# ---------------------------------------------------------------------------------------------------------
# preview contact sheet

_STATE_BGR = {"red": (40, 40, 230), "green": (60, 200, 60), "none": (128, 128, 128)}


def _preview_indices(plan: VideoPlan, count: int = 8) -> list[int]:
    """Frames to show: evenly spread, nudged so that each aspect shown in the clip appears at least once."""
    n = plan.spec.n_frames
    picks = [min(n - 1, int((j + 0.5) * n / count)) for j in range(count)]
    for aspect in ("green", "red", "dark"):
        where = np.nonzero(plan.aspects == aspect)[0]
        if len(where) and not any(plan.aspects[p] == aspect for p in picks):
            picks[-1 if aspect == "dark" else 0 if aspect == "green" else 1] = int(where[len(where) // 2])
    return sorted(set(picks))


def draw_ground_truth(frame: np.ndarray, gt: GroundTruthBox | None) -> np.ndarray:
    """A copy of ``frame`` with the housing box (state colour) and the lit-figure box (white) drawn."""
    img = frame.copy()
    if gt is None:
        return img
    th = max(2, img.shape[0] // 360)
    x0, y0, x1, y1 = (int(round(v)) for v in gt.xyxy)
    colour = _STATE_BGR.get(gt.extra.get("state", "none"), (200, 200, 200))
    cv2.rectangle(img, (x0 - th, y0 - th), (x1 + th, y1 + th), colour, th)
    if gt.lit_xyxy is not None:
        a0, b0, a1, b1 = (int(round(v)) for v in gt.lit_xyxy)
        cv2.rectangle(img, (a0, b0), (a1, b1), (255, 255, 255), max(1, th // 2))
    return img


def _crop_around(frame: np.ndarray, box, pad: float = 0.8) -> np.ndarray:
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    side = max(w, h) * (1 + 2 * pad) / 2
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    X0, Y0 = int(max(0, cx - side * 0.75)), int(max(0, cy - side))
    X1, Y1 = int(min(frame.shape[1], cx + side * 0.75)), int(min(frame.shape[0], cy + side))
    crop = frame[Y0:Y1, X0:X1]
    return crop if crop.size else frame


def timeline_panel(
    audio: np.ndarray,
    sample_rate: int,
    intervals: list[Interval],
    seconds: float,
    boxes: list[GroundTruthBox] | None = None,
    width: int = 1920,
) -> np.ndarray:
    """Spectrogram of the soundtrack over the label timeline (red/green bar) and, when given, the housing's
    visible fraction (white) and its vertical position in the frame (cyan, the gait bob of moving clips)."""
    from scipy.signal import resample_poly

    from avtl.synth.preview import spectrogram_image

    x = np.asarray(audio, np.float32)
    sr = sample_rate
    if sr > 16000 and sr % 16000 == 0:
        x, sr = resample_poly(x, 1, sr // 16000).astype(np.float32), 16000
    spec_img = spectrogram_image(x, sr, width=width, height=240, max_hz=8000.0)
    bar = np.zeros((28, width, 3), np.uint8)
    for iv in intervals:
        a, b = int(iv.start_s / seconds * width), int(iv.end_s / seconds * width)
        bar[:, a:b] = _STATE_BGR.get(iv.state.value, (128, 128, 128))
        cv2.putText(
            bar, iv.state.value, (a + 4, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
    parts = [spec_img, bar]
    if boxes:
        trace = np.full((90, width, 3), 24, np.uint8)
        t = np.array([b.time_s for b in boxes])
        xs = (t / seconds * (width - 1)).astype(int)
        vis = np.array([b.visible for b in boxes])
        cy = np.array([(b.xyxy[1] + b.xyxy[3]) / 2 for b in boxes])
        vis_y = (84 - vis * 78).astype(int)
        pts = np.stack([xs, vis_y], axis=1).astype(np.int32)
        cv2.polylines(trace, [pts], False, (235, 235, 235), 1, cv2.LINE_AA)
        if np.ptp(cy) > 0:  # scaled to at least 20 px so a still camera's pixel of jitter stays flat
            span = max(float(np.ptp(cy)), 20.0)
            cy_y = (45 + (cy - (cy.max() + cy.min()) / 2) / span * 78).astype(int)
            cv2.polylines(
                trace, [np.stack([xs, cy_y], axis=1).astype(np.int32)], False, (230, 200, 40), 1, cv2.LINE_AA
            )
        cv2.putText(
            trace,
            "visible fraction (white), housing centre y (cyan)",
            (6, 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (200, 200, 200),
            1,
            cv2.LINE_AA,
        )
        parts.append(trace)
    return np.vstack(parts)


def write_preview_sheet(
    path: str | Path,
    spec: VideoSpec,
    plan: VideoPlan,
    captured: list[tuple[np.ndarray, GroundTruthBox | None]],
    audio: np.ndarray,
    sample_rate: int,
    intervals: list[Interval],
    boxes: list[GroundTruthBox] | None = None,
) -> Path:
    """PNG contact sheet: sample frames with the ground truth drawn, crops of the housing, and the
    spectrogram over the label timeline."""
    from avtl.synth.preview import contact_sheet

    tiles = []
    for frame, gt in captured:
        cap = f"t={gt.time_s:.1f}s {gt.extra['aspect']} vis={gt.visible:.2f}" if gt else "housing out of view"
        tiles.append((cap, draw_ground_truth(frame, gt)))
    for frame, gt in captured:
        if gt is not None:
            tiles.append(
                (
                    f"crop t={gt.time_s:.1f}s {gt.extra['state']} ({gt.extra['aspect']})",
                    _crop_around(frame, gt.xyxy),
                )
            )
    sheet = contact_sheet(tiles, columns=4, tile_size=(480, 270))
    title = np.full((34, sheet.shape[1], 3), 16, np.uint8)
    text = (
        f"avtl synth video: {spec.condition}, seed {spec.seed}, {spec.seconds:g}s, {spec.width}x{spec.height}"
        f"@{spec.fps}, {plan.lighting}, profile {spec.profile}, housing {plan.housing_px[0]:.0f}->"
        f"{plan.housing_px[1]:.0f}px" + (f", gait {plan.gait_hz:.2f} Hz" if plan.gait_hz else "")
    )
    cv2.putText(title, text, (8, 23), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (240, 240, 240), 1, cv2.LINE_AA)
    panel = timeline_panel(audio, sample_rate, intervals, spec.seconds, boxes, width=sheet.shape[1])
    out = np.vstack([title, sheet, panel])
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(p), out):
        raise RuntimeError(f"{p}: could not write the preview PNG")
    return p
