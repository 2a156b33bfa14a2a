"""Procedural street scenes seen from a small robot's camera, and the camera that films them.

A pinhole camera 0.3-0.6 m above the near kerb looks across the road along a zebra crossing at the far kerb.
Everything is placed in metres and projected, so sizes shrink with distance the way a low camera sees them:
the road is strongly foreshortened, the far kerb sits just under the horizon and signals sit well above it.

The scene holds the distractors that fool naive colour counting: vehicle tail and brake lights, red
no-stopping signs and shop logos, trees, green shop signs and vehicle traffic signals (red/amber/green). It is
built as a reflectance layer lit by an ambient colour plus an emissive layer (lamps, windows, signals, car
lights) that blooms, which gives day, dusk and night from the same geometry; backlight puts a low sun in
frame and darkens the foreground.

``make_street`` runs once per clip (about a second at 1080p); ``composite`` and ``CameraModel.apply`` are the
per-frame path and cost a few milliseconds at 1080p.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

LIGHTINGS = ("day", "dusk", "night")


@dataclass(frozen=True)
class PoleAnchor:
    """Where a PTL housing can hang, in image pixels.

    ``x`` is the pole centre, ``bottom_y`` the housing's lower edge (the housing extends upward from it),
    ``height_range`` the housing heights (px) that match the pole's distance for real housings 0.6-0.8 m tall.
    ``distance_m`` is the pole's distance from the camera, ``pole_width_px`` the pole's drawn width.
    """

    x: float
    bottom_y: float
    height_range: tuple[float, float]
    distance_m: float
    pole_width_px: float
    role: str = (
        "main"  # "main" (far kerb, serves this crossing), "pair" (other end of the crossing line), "far"
    )


@dataclass
class Street:
    """One generated street: the background image and the geometry needed to label and populate it."""

    image: np.ndarray  # BGR uint8 (H, W, 3)
    lighting: str
    horizon_y: float
    focal_px: float
    camera_height_m: float
    far_kerb_distance_m: float
    far_kerb_y: float
    crossing_midline: tuple[
        float, float, float, float
    ]  # x1, y1 (near end, clipped to the image), x2, y2 (far kerb)
    anchors: list[PoleAnchor]
    ambient: float  # 0-1 brightness of reflective surfaces, for occluders drawn later
    ambient_bgr: tuple[float, float, float]
    sun_xy: tuple[float, float] | None  # low sun in frame (backlight), for lens glare
    crossing_blocked: bool = False  # someone or something stands on the crossing (ImVisible's "block")
    distractors: list[tuple[str, tuple[float, float, float, float]]] = field(default_factory=list)

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    def ground_y(self, distance_m: float) -> float:
        return self.horizon_y + self.focal_px * self.camera_height_m / distance_m

    def project(self, lateral_m: float, distance_m: float, height_m: float) -> tuple[float, float]:
        """Image point of a world point ``lateral_m`` right of the optical axis, ``height_m`` above ground."""
        u = self.width / 2 + self.focal_px * lateral_m / distance_m
        v = self.horizon_y - self.focal_px * (height_m - self.camera_height_m) / distance_m
        return u, v


# ---------------------------------------------------------------------------------------------------------
# small drawing helpers (all on uint8 BGR layers)


def _c(v) -> tuple[int, int, int]:
    return tuple(min(255, max(0, round(float(x)))) for x in v)


def _jitter(rng, bgr, amount=12):
    return _c(np.asarray(bgr, np.float32) + rng.uniform(-amount, amount, 3))


def _rect(img, x0, y0, x1, y1, colour):
    cv2.rectangle(
        img, (int(round(x0)), int(round(y0))), (int(round(x1)) - 1, int(round(y1)) - 1), _c(colour), -1
    )


def _poly(img, pts, colour):
    arr = np.round(np.asarray(pts, np.float64) * 16).astype(np.int32)
    cv2.fillPoly(img, [arr], _c(colour), cv2.LINE_AA, shift=4)


def _disc(img, x, y, r, colour):
    cv2.circle(
        img,
        (int(round(x * 16)), int(round(y * 16))),
        max(1, int(round(r * 16))),
        _c(colour),
        -1,
        cv2.LINE_AA,
        4,
    )


def draw_pedestrian(
    img: np.ndarray,
    x: float,
    foot_y: float,
    height_px: float,
    rng: np.random.Generator,
    ambient: float = 1.0,
    facing: int | None = None,
) -> tuple[float, float, float, float]:
    """Paint a pedestrian (clothes in random colours, some red or green) standing at ``(x, foot_y)``.

    Returns its xyxy box. Used for the far footpath and as an occluder in front of a housing.
    """
    h = float(height_px)
    w = 0.28 * h
    facing = facing if facing is not None else int(rng.choice([-1, 1]))
    palette = [
        (40, 40, 40),
        (90, 60, 30),
        (160, 160, 160),
        (30, 30, 150),
        (40, 110, 40),
        (120, 80, 60),
        (200, 200, 200),
    ]
    top = _c(
        np.asarray(palette[int(rng.integers(len(palette)))]) * ambient + rng.uniform(-10, 10, 3) * ambient
    )
    legs = _c(np.asarray(palette[int(rng.integers(3))]) * ambient)
    skin = _c(np.asarray(rng.choice([[90, 120, 170], [60, 90, 140], [40, 60, 90]]), np.float32) * ambient)
    stride = rng.uniform(0, 0.12) * h
    # legs
    _poly(
        img,
        [
            (x - 0.1 * w, foot_y - 0.48 * h),
            (x + 0.15 * w, foot_y - 0.48 * h),
            (x + stride * 0.5 + 0.08 * w, foot_y),
            (x + stride * 0.5 - 0.12 * w, foot_y),
        ],
        legs,
    )
    _poly(
        img,
        [
            (x - 0.15 * w, foot_y - 0.48 * h),
            (x + 0.1 * w, foot_y - 0.48 * h),
            (x - stride * 0.5 + 0.12 * w, foot_y),
            (x - stride * 0.5 - 0.08 * w, foot_y),
        ],
        legs,
    )
    # torso and arms
    _poly(
        img,
        [
            (x - 0.45 * w, foot_y - 0.82 * h),
            (x + 0.45 * w, foot_y - 0.82 * h),
            (x + 0.38 * w, foot_y - 0.46 * h),
            (x - 0.38 * w, foot_y - 0.46 * h),
        ],
        top,
    )
    _poly(
        img,
        [
            (x - 0.5 * w, foot_y - 0.8 * h),
            (x - 0.36 * w, foot_y - 0.8 * h),
            (x - 0.42 * w, foot_y - 0.5 * h),
            (x - 0.56 * w, foot_y - 0.52 * h),
        ],
        top,
    )
    _poly(
        img,
        [
            (x + 0.36 * w, foot_y - 0.8 * h),
            (x + 0.5 * w, foot_y - 0.8 * h),
            (x + 0.56 * w, foot_y - 0.52 * h),
            (x + 0.42 * w, foot_y - 0.5 * h),
        ],
        top,
    )
    _disc(img, x + facing * 0.03 * w, foot_y - 0.9 * h, 0.075 * h, skin)
    if rng.random() < 0.5:  # hair or hat
        cv2.ellipse(
            img,
            (int(x + facing * 0.03 * w), int(foot_y - 0.92 * h)),
            (int(0.078 * h), int(0.05 * h)),
            0,
            180,
            360,
            _c(np.array([20, 25, 30]) * ambient),
            -1,
            cv2.LINE_AA,
        )
    return (x - 0.6 * w, foot_y - 0.98 * h, x + 0.6 * w, foot_y)


def draw_pole(img, x, top_y, bottom_y, width_px, colour, highlight=True):
    """A vertical cylindrical pole with a lit side (reads as round, not as a flat stripe)."""
    x0, x1 = x - width_px / 2, x + width_px / 2
    _rect(img, x0, top_y, x1, bottom_y, colour)
    if highlight and width_px >= 3:
        hl = np.asarray(colour, np.float32) * 1.35 + 10
        _rect(img, x0 + width_px * 0.2, top_y, x0 + width_px * 0.45, bottom_y, hl)
        _rect(img, x1 - width_px * 0.2, top_y, x1, bottom_y, np.asarray(colour, np.float32) * 0.7)


# ---------------------------------------------------------------------------------------------------------


_AMBIENT = {
    # (brightness range, BGR tint) of the light on reflective surfaces
    "day": ((0.85, 1.1), (1.0, 1.0, 1.0)),
    "dusk": ((0.35, 0.55), (0.95, 0.85, 1.05)),
    "night": ((0.14, 0.24), (0.95, 1.0, 1.15)),
}


def _sky(h, w, horizon_y, lighting, rng):
    y = np.arange(h, dtype=np.float32)[:, None] / max(1.0, horizon_y)
    t = np.clip(y, 0, 1)[..., None]
    if lighting == "day":
        top = np.array(rng.choice([[200, 140, 90], [215, 170, 120], [190, 180, 170]]), np.float32)
        bottom = np.array([235, 225, 215], np.float32) + rng.uniform(-10, 10, 3)
    elif lighting == "dusk":
        top = np.array([120, 70, 60], np.float32) + rng.uniform(-15, 15, 3)
        bottom = np.array([110, 150, 235], np.float32) + rng.uniform(-20, 15, 3)
    else:
        top = np.array([30, 15, 10], np.float32)
        bottom = np.array([60, 50, 45], np.float32) + rng.uniform(-10, 10, 3)
    sky = top * (1 - t) + bottom * t
    sky = np.broadcast_to(sky, (h, w, 3)).copy()
    if lighting == "day" and rng.random() < 0.6:  # soft clouds
        n = cv2.resize(rng.random((6, 10)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        sky += (np.clip(n - 0.5, 0, 1) * 80)[..., None]
    return np.clip(sky, 0, 255).astype(np.uint8)


def make_street(
    width: int,
    height: int,
    rng: np.random.Generator,
    lighting: str = "day",
    *,
    crossing_distance_m: float | None = None,
    camera_height_m: float | None = None,
    backlight: bool | None = None,
    n_vehicles: int | None = None,
    hfov_deg: float | None = None,
    horizon_frac: float | None = None,
) -> Street:
    """Generate one street scene ``width x height`` under ``lighting`` ("day", "dusk" or "night").

    ``crossing_distance_m`` is the distance to the far kerb (drawn 5-28 m when None) and sets the size of the
    housing at the main anchor; ``backlight`` forces a low sun in frame; ``n_vehicles`` forces the number of
    vehicles on the road; ``hfov_deg`` (62-78 when None) and ``horizon_frac`` (horizon row / height, 0.55-0.68
    when None; larger = camera pitched further up) fix the camera.
    The main anchors are kept clear of parked vehicles so that occlusion is something
    callers add on purpose.
    """
    if lighting not in LIGHTINGS:
        raise ValueError(f"lighting must be one of {LIGHTINGS}, not {lighting!r}")
    W, H = int(width), int(height)
    hfov = math.radians(hfov_deg if hfov_deg is not None else rng.uniform(62, 78))
    f = W / 2 / math.tan(hfov / 2)
    cam_h = camera_height_m if camera_height_m is not None else rng.uniform(0.3, 0.6)
    # pitched slightly up to see the signal heads: the horizon sits below the image centre
    horizon = H * (horizon_frac if horizon_frac is not None else rng.uniform(0.55, 0.68))
    D = crossing_distance_m if crossing_distance_m is not None else float(rng.uniform(5.0, 28.0))
    footpath = rng.uniform(3.0, 5.5)
    Db = D + footpath
    if backlight is None:
        backlight = lighting != "night" and rng.random() < 0.18
    amb_range, amb_tint = _AMBIENT[lighting]
    ambient = float(rng.uniform(*amb_range)) * (0.7 if backlight else 1.0)

    def gy(d):
        return horizon + f * cam_h / d

    def proj(xm, d, zm):
        return W / 2 + f * xm / d, horizon - f * (zm - cam_h) / d

    alb = np.zeros((H, W, 3), np.uint8)  # reflectance
    emi = np.zeros((H, W, 3), np.uint8)  # light sources (x2 gain when combined)
    distractors: list[tuple[str, tuple[float, float, float, float]]] = []

    sky = _sky(H, W, horizon, lighting, rng)

    # --- distant skyline (hazy blocks) then the facade row behind the far footpath
    far_d = Db + rng.uniform(25, 60)
    x = -W * 0.05
    while x < W * 1.05:
        bw = rng.uniform(0.05, 0.2) * W
        top = horizon - f * rng.uniform(8, 40) / far_d
        _rect(alb, x, top, x + bw, gy(far_d) + 1, _jitter(rng, (150, 145, 140), 20))
        if lighting != "day":
            for _ in range(int(rng.integers(0, 12))):
                wx, wy = rng.uniform(x, x + bw), rng.uniform(top, gy(far_d))
                _rect(emi, wx, wy, wx + 2, wy + 2, (60, 120, 160))
        x += bw * rng.uniform(0.7, 1.1)

    # skyline lights are hidden by the facade row drawn over them
    alb_skyline = alb.copy()
    emi_far, emi = emi, np.zeros_like(emi)
    facade_bottom = gy(Db)
    px_m = f / Db
    x_m = -(W / 2) / px_m - 2
    right_m = (W / 2) / px_m + 2
    brick = [
        (60, 70, 140),
        (80, 90, 120),
        (150, 150, 150),
        (170, 180, 190),
        (120, 120, 110),
        (90, 110, 150),
        (200, 200, 195),
        (70, 80, 90),
    ]
    while x_m < right_m:
        bw_m = rng.uniform(5, 16)
        bh_m = rng.uniform(4, 25)
        if rng.random() < 0.12:  # a gap in the row, sky shows through
            x_m += rng.uniform(2, 6)
            continue
        u0, v0 = proj(x_m, Db, bh_m)
        u1, _ = proj(x_m + bw_m, Db, 0)
        base = np.array(brick[int(rng.integers(len(brick)))], np.float32) + rng.uniform(-15, 15, 3)
        _rect(alb, u0, v0, u1, facade_bottom + 1, base)
        # a parapet/cornice band at the roof line and a darker band at each floor slab
        c1 = proj(x_m, Db, bh_m - rng.uniform(0.3, 0.7))[1]
        _rect(alb, u0, v0, u1, c1, base * rng.choice([0.75, 1.2]))
        # windows on upper floors
        floor_m = rng.uniform(3.0, 3.8)
        win_w_m, win_gap_m = rng.uniform(0.9, 1.6), rng.uniform(0.6, 1.6)
        glass = np.array(rng.choice([[90, 70, 50], [120, 110, 100], [70, 60, 55]]), np.float32)
        z = 4.2
        while z + 1.2 < bh_m:
            xw = x_m + 0.8
            while xw + win_w_m < x_m + bw_m - 0.5:
                a0 = proj(xw, Db, z + 1.6)
                a1 = proj(xw + win_w_m, Db, z)
                _rect(alb, a0[0], a0[1], a1[0], a1[1], glass + rng.uniform(-10, 20, 3))
                if lighting != "day" and rng.random() < 0.3:
                    _rect(emi, a0[0], a0[1], a1[0], a1[1], _jitter(rng, (22, 45, 65), 12))
                xw += win_w_m + win_gap_m
            z += floor_m
        # shopfront: glass, awning, sign board (green and red signs live here)
        s0 = proj(x_m + 0.3, Db, 3.1)
        s1 = proj(x_m + bw_m - 0.3, Db, 0.1)
        _rect(alb, s0[0], s0[1], s1[0], s1[1], (45, 40, 38))
        if lighting != "day" and rng.random() < 0.7:
            interior = np.array([14, 20, 27], np.float32) * rng.uniform(0.5, 1.3) + rng.uniform(-2, 2, 3)
            _rect(emi, s0[0], s0[1], s1[0], s1[1], interior)
        # mullions split the glass into panes
        for mx in np.arange(x_m + 0.3, x_m + bw_m - 0.3, rng.uniform(1.2, 2.5)):
            m0 = proj(mx, Db, 3.1)
            _rect(alb, m0[0], m0[1], m0[0] + max(1.0, 0.08 * px_m), s1[1], (90, 90, 90))
        sign_kind = rng.choice(["green", "red", "plain", "plain", "none"], p=[0.25, 0.25, 0.25, 0.1, 0.15])
        if sign_kind != "none":
            g0 = proj(x_m + 0.5, Db, 4.0)
            g1 = proj(x_m + bw_m * rng.uniform(0.5, 0.95) - 0.5, Db, 3.2)
            if sign_kind == "green":
                col = hsv_colour(rng.uniform(55, 95), rng.uniform(150, 255), rng.uniform(110, 200))
            elif sign_kind == "red":
                col = hsv_colour(
                    rng.choice([rng.uniform(170, 180), rng.uniform(0, 6)]),
                    rng.uniform(170, 255),
                    rng.uniform(140, 220),
                )
            else:
                col = _jitter(rng, (200, 200, 200), 40)
            _rect(alb, g0[0], g0[1], g1[0], g1[1], col)
            if lighting != "day" and rng.random() < 0.6:
                _rect(emi, g0[0], g0[1], g1[0], g1[1], np.asarray(col, np.float32) * 0.3)
            # lettering
            n_letters = int(rng.integers(3, 9))
            lh = (g1[1] - g0[1]) * 0.5
            lx = g0[0] + lh * 0.5
            letter = (245, 245, 245) if sign_kind != "plain" else (30, 30, 30)
            for _ in range(n_letters):
                if lx + lh * 0.6 > g1[0]:
                    break
                _rect(alb, lx, g0[1] + lh * 0.5, lx + lh * 0.55, g0[1] + lh * 1.5, letter)
                lx += lh * 0.8
            if sign_kind != "plain":
                distractors.append((f"{sign_kind}_sign", (g0[0], g0[1], g1[0], g1[1])))
            if sign_kind == "red" and rng.random() < 0.5:  # round logo
                r = (g1[1] - g0[1]) * 0.7
                _disc(alb, g1[0] - r * 1.2, (g0[1] + g1[1]) / 2, r, col)
        if rng.random() < 0.4:  # awning
            a0 = proj(x_m + 0.2, Db - 1.2, 3.1)
            a1 = proj(x_m + bw_m - 0.2, Db - 1.2, 2.6)
            _rect(alb, a0[0], a0[1], a1[0], a1[1], _jitter(rng, (60, 60, 60), 40))
        x_m += bw_m

    # facade lights (windows, shopfronts, signs) are hidden by anything drawn in front of them from here on
    alb_facade = alb.copy()
    emi_back, emi = emi, np.zeros_like(emi)

    # --- far footpath and kerb
    kerb_y = gy(D)
    kerb_top = proj(0, D, 0.15)[1]
    _rect(alb, 0, facade_bottom, W, kerb_top, _jitter(rng, (150, 155, 160), 15))
    _rect(alb, 0, kerb_top, W, kerb_y + max(1.0, f * 0.02 / D), _jitter(rng, (185, 190, 195), 10))

    # --- road surface with texture, lane lines and the zebra crossing
    road_col = np.array(rng.choice([[70, 70, 72], [85, 85, 88], [60, 62, 66]]), np.float32)
    y0 = int(kerb_y)
    road_h = H - y0
    if road_h > 0:
        noise = cv2.resize(
            rng.normal(0, 1, (max(2, road_h // 8), max(2, W // 8))).astype(np.float32), (W, road_h)
        )
        road = (
            road_col[None, None, :]
            + noise[..., None] * 6
            + rng.normal(0, 4, (road_h, W, 1)).astype(np.float32)
        )
        alb[y0:] = np.clip(road, 0, 255).astype(np.uint8)
    # gutter shadow
    _rect(alb, 0, kerb_y, W, kerb_y + max(1.0, f * 0.08 / D), road_col * 0.6)
    # dashed lane line along the road (parallel to the kerb, so it is horizontal in the image)
    for lane_d in np.arange(D - 3.4, 1.5, -3.4):
        ly = gy(lane_d)
        dash_m = 3.0
        xs = np.arange(-60, 60, 9.0) + rng.uniform(0, 9)
        for xm in xs:
            a = proj(xm, lane_d, 0)[0]
            b = proj(xm + dash_m, lane_d, 0)[0]
            _rect(alb, a, ly - max(1, f * 0.06 / lane_d), b, ly + max(1, f * 0.06 / lane_d), (200, 200, 200))

    xc = rng.uniform(-2.0, 2.0)
    cw = rng.uniform(3.0, 5.0)
    stripe = rng.uniform(0.45, 0.6)
    paint = np.array([225, 228, 230], np.float32) * rng.uniform(0.85, 1.0)
    d = D - 0.4
    near_d = cam_h * f / max(1.0, H - horizon) * 0.9
    if rng.random() < 0.8:  # zebra stripes (ImVisible's Shanghai crossings)
        while d - stripe > near_d:
            p0 = proj(xc - cw / 2, d, 0)
            p1 = proj(xc + cw / 2, d, 0)
            p2 = proj(xc + cw / 2, d - stripe, 0)
            p3 = proj(xc - cw / 2, d - stripe, 0)
            wear = paint * rng.uniform(0.8, 1.0)
            _poly(alb, [p0, p1, p2, p3], wear)
            d -= 2 * stripe
    else:  # two transverse lines, as at Australian signalised crossings
        lw = rng.uniform(0.12, 0.2)
        for edge in (xc - cw / 2, xc + cw / 2 - lw):
            _poly(
                alb,
                [
                    proj(edge, d, 0),
                    proj(edge + lw, d, 0),
                    proj(edge + lw, near_d * 0.5, 0),
                    proj(edge, near_d * 0.5, 0),
                ],
                paint,
            )
    near_pt = proj(xc, near_d * 0.5, 0)
    far_pt = proj(xc, D, 0)
    # ImVisible's midline is the visible part: clip the segment to the image
    midline = clip_segment(near_pt, far_pt, W, H) or (float(far_pt[0]), float(far_pt[1])) * 2

    # --- anchors: PTL poles at the far kerb at either end of the crossing line, and a far one
    anchors: list[PoleAnchor] = []
    pole_col = np.array(rng.choice([[130, 130, 125], [60, 60, 60], [110, 120, 110]]), np.float32)
    side = 1 if rng.random() < 0.5 else -1
    sides = [side, -side]
    for i, s in enumerate(sides):
        pd = D + 0.5
        px_ = xc + s * (cw / 2 + rng.uniform(0.4, 1.2))
        mount = rng.uniform(2.0, 2.5)
        u, vb = proj(px_, pd, mount)
        if not (0.04 * W < u < 0.96 * W):
            continue
        anchors.append(
            PoleAnchor(
                u, vb, (0.6 * f / pd, 0.8 * f / pd), pd, max(2.0, 0.11 * f / pd), "main" if i == 0 else "pair"
            )
        )
    far_pd = rng.uniform(35, 70)
    far_x = rng.uniform(-0.35, 0.35) * W * far_pd / f
    u, vb = proj(far_x, far_pd, rng.uniform(2.1, 2.5))
    anchors.append(
        PoleAnchor(u, vb, (0.6 * f / far_pd, 0.8 * f / far_pd), far_pd, max(1.5, 0.11 * f / far_pd), "far")
    )

    # far-kerb furniture, drawn back to front: trees, poles, signals, pedestrians
    items = []
    for _ in range(int(rng.integers(1, 5))):
        items.append(("tree", D + rng.uniform(1.0, footpath - 0.5), rng.uniform(-25, 25)))
    for _ in range(int(rng.integers(0, 3))):
        items.append(("lamp", D + 0.4, rng.uniform(-20, 20)))
    for _ in range(int(rng.integers(0, 3))):
        items.append(("nostop", D + 0.35, rng.uniform(-15, 15)))
    for _ in range(int(rng.integers(0, 3))):
        items.append(("vsignal", D + 0.5, rng.uniform(-15, 15)))
    for _ in range(int(rng.integers(0, 6))):
        items.append(("person", D + rng.uniform(0.6, footpath - 0.3), rng.uniform(-15, 15)))
    items.sort(key=lambda it: -it[1])
    for kind, dist, lat in items:
        u, vg = proj(lat, dist, 0)
        if not (-0.1 * W < u < 1.1 * W):
            continue
        s = f / dist
        if any(abs(u - a.x) < a.height_range[1] * 0.6 for a in anchors) and kind in (
            "vsignal",
            "nostop",
            "lamp",
        ):
            continue  # keep the housing's own pole readable
        if kind == "tree":
            trunk_h = rng.uniform(2.0, 3.5)
            draw_pole(alb, u, vg - trunk_h * s, vg, 0.25 * s, _jitter(rng, (40, 55, 70), 10), highlight=False)
            crown_r = rng.uniform(1.5, 3.0) * s
            cy = vg - (trunk_h + crown_r / s * 0.6) * s
            base_hue, base_val = rng.uniform(35, 70), rng.uniform(80, 140)
            # a shaded core of the crown first, so the leaf clusters over it never leave see-through holes
            for _ in range(int(rng.integers(3, 6))):
                ex, ey = rng.normal(0, crown_r * 0.25), rng.normal(0, crown_r * 0.2)
                axes = (
                    max(1, int(crown_r * rng.uniform(0.45, 0.7))),
                    max(1, int(crown_r * rng.uniform(0.35, 0.55))),
                )
                core_col = hsv_colour(base_hue + rng.normal(0, 4), rng.uniform(120, 200), base_val * 0.5)
                cv2.ellipse(alb, (int(u + ex), int(cy + ey)), axes, 0, 0, 360, core_col, -1, cv2.LINE_AA)
            # many small leaf clusters, darker underneath and inside, lit on top: reads as foliage
            n_leaf = int(np.clip(crown_r * 3.0, 50, 400))
            for _ in range(n_leaf):
                ox, oy = rng.normal(0, crown_r * 0.5), rng.normal(0, crown_r * 0.38)
                light = min(1.3, max(0.45, 0.8 - oy / crown_r * 0.5 + rng.normal(0, 0.15)))
                leaf = hsv_colour(
                    base_hue + rng.normal(0, 6),
                    rng.uniform(110, 230),
                    base_val * light * rng.uniform(0.8, 1.15),
                )
                _disc(alb, u + ox, cy + oy, rng.uniform(0.06, 0.2) * crown_r, leaf)
            distractors.append(("tree", (u - crown_r, cy - crown_r, u + crown_r, vg)))
        elif kind == "lamp":
            top = vg - 7.5 * s
            draw_pole(alb, u, top, vg, 0.15 * s, (110, 110, 110))
            cv2.line(
                alb, (int(u), int(top)), (int(u - 1.5 * s), int(top)), (110, 110, 110), max(1, int(0.08 * s))
            )
            if lighting != "day":
                _disc(emi, u - 1.5 * s, top + 0.1 * s, 0.3 * s, (120, 200, 250))
        elif kind == "nostop":
            draw_pole(alb, u, vg - 2.6 * s, vg, 0.06 * s, (150, 150, 150))
            r = 0.22 * s
            cy = vg - 2.4 * s
            _rect(alb, u - r, cy - r, u + r, cy + r * 1.6, (235, 235, 235))
            cv2.circle(
                alb,
                (int(u), int(cy)),
                max(1, int(r * 0.85)),
                (30, 30, 200),
                max(1, int(r * 0.2)),
                cv2.LINE_AA,
            )
            cv2.line(
                alb,
                (int(u - r * 0.6), int(cy - r * 0.6)),
                (int(u + r * 0.6), int(cy + r * 0.6)),
                (30, 30, 200),
                max(1, int(r * 0.2)),
                cv2.LINE_AA,
            )
            distractors.append(("red_sign", (u - r, cy - r, u + r, cy + r * 1.6)))
        elif kind == "vsignal":
            draw_pole(alb, u, vg - 3.6 * s, vg, 0.12 * s, pole_col)
            _vehicle_signal(alb, emi, u, vg - 3.5 * s, s, rng, distractors)
        elif kind == "person":
            draw_pedestrian(alb, u, vg, rng.uniform(1.5, 1.9) * s, rng)

    # PTL poles last among the far furniture, so the housing always hangs on a visible pole
    for a in anchors:
        d_a = a.distance_m
        s = f / d_a
        vg = proj(0, d_a, 0)[1]
        pole_top = vg - rng.uniform(3.3, 4.2) * s
        if a.role != "far" and rng.random() < 0.35:
            # a vehicle signal head on the same pole, above the housing: the classic colour-counting trap
            vs_top = a.bottom_y - a.height_range[1] * 1.1 - 0.15 * s - 1.0 * s
            pole_top = min(pole_top, vs_top - 0.1 * s)
            draw_pole(alb, a.x, pole_top, vg, a.pole_width_px, pole_col)
            _vehicle_signal(alb, emi, a.x, vs_top, s, rng, distractors)
        else:
            draw_pole(alb, a.x, pole_top, vg, a.pole_width_px, pole_col)
        if rng.random() < 0.6:  # push-button box on the pole, under the housing
            _rect(alb, a.x - 0.09 * s, vg - 1.2 * s, a.x + 0.09 * s, vg - 0.9 * s, (40, 120, 170))

    # --- pedestrians on the crossing (ImVisible's "blocked"), kept clear of the housings
    crossing_blocked = False
    n_walkers = int(rng.choice([0, 0, 0, 1, 1, 2]))
    for _ in range(n_walkers * 3):
        if n_walkers <= 0:
            break
        wd = rng.uniform(max(3.0, D * 0.35), max(3.2, D - 0.8))
        wl = xc + rng.uniform(-cw / 2, cw / 2)
        u, vg = proj(wl, wd, 0)
        ph = rng.uniform(1.55, 1.9) * f / wd
        top = vg - ph
        if not (0 < u < W) or any(
            abs(u - an.x) < 0.4 * ph + an.height_range[1] and top < an.bottom_y + 4
            for an in anchors
            if an.role != "far"
        ):
            continue
        box = draw_pedestrian(alb, u, vg, ph, rng)
        distractors.append(("pedestrian", box))
        crossing_blocked = True
        n_walkers -= 1

    # --- vehicles on the road (side view), kept clear of the main anchors
    nv = n_vehicles if n_vehicles is not None else int(rng.integers(0, 4))
    placed = 0
    for _ in range(nv * 4):
        if placed >= nv:
            break
        vd = rng.uniform(max(4.0, D * 0.55), max(4.5, D - 1.2))
        lat = rng.uniform(-20, 20)
        length, vh = rng.uniform(3.8, 5.0), rng.uniform(1.35, 1.7)
        a0 = proj(lat, vd, vh)
        a1 = proj(lat + length, vd, 0)
        if a1[0] < 0 or a0[0] > W:
            continue
        if vd < 7.0 and rng.random() < 0.75:
            continue  # near-lane cars fill half the frame from a robot's height: keep them rare
        if any(
            a0[0] - 5 < an.x < a1[0] + 5 and a0[1] < an.bottom_y + 5 for an in anchors if an.role != "far"
        ):
            continue
        _draw_car(alb, emi, a0[0], a0[1], a1[0], a1[1], rng, lighting, distractors)
        # a car over the crossing line blocks it
        mx = np.interp(a1[1], [midline[3], midline[1]], [midline[2], midline[0]])
        if a0[0] < mx < a1[0] and midline[3] <= a1[1]:
            crossing_blocked = True
        placed += 1

    # --- light it: reflectance x ambient + emissive (+ bloom), sky unlit by ambient
    emi_back[_changed(alb, alb_facade)] = 0
    emi_far[_changed(alb, alb_skyline)] = 0
    emi_back = cv2.add(emi_back, emi_far)
    emi = cv2.add(emi, emi_back)
    sky_mask = cv2.transform(alb, _ONES) == 0
    # dirt, weathering and uneven light: a low-frequency multiplicative texture over all surfaces
    grime = rng.normal(0, 1, (max(2, H // 40), max(2, W // 40))).astype(np.float32)
    grime = cv2.resize(grime, (W, H), interpolation=cv2.INTER_CUBIC)
    shade = ambient * (1.0 + 0.035 * grime)
    lit = alb.astype(np.float32) * np.asarray(amb_tint, np.float32) * shade[..., None]
    lit[sky_mask] = sky[sky_mask].astype(np.float32)
    e = emi.astype(np.float32) * 2.0
    # only bright sources bloom; a dimly lit shop window must not double its own brightness
    small = cv2.resize(
        np.maximum(e - 70.0, 0.0), (max(1, W // 4), max(1, H // 4)), interpolation=cv2.INTER_AREA
    )
    bloom_gain = {"day": 0.35, "dusk": 0.8, "night": 1.4}[lighting]
    bloom = cv2.GaussianBlur(small, (0, 0), max(1.0, W / 400))
    bloom = cv2.resize(bloom, (W, H), interpolation=cv2.INTER_LINEAR)
    out = lit + e * (0.5 if lighting == "day" else 1.0) + bloom * bloom_gain
    sun = None
    if backlight:
        sx, sy = rng.uniform(0.15, 0.85) * W, rng.uniform(0.05, 0.45) * horizon
        sun = (float(sx), float(sy))
        yy, xx = np.ogrid[:H, :W]
        r2 = ((xx - sx) ** 2 + (yy - sy) ** 2) / (0.08 * W) ** 2
        glow = np.exp(-r2)[..., None] * 255 * 1.6 + np.exp(-r2 / 25)[..., None] * 90
        out += glow * np.array([0.9, 0.97, 1.0], np.float32)
    image = np.clip(out, 0, 255).astype(np.uint8)
    return Street(
        image=image,
        lighting=lighting,
        horizon_y=float(horizon),
        focal_px=float(f),
        camera_height_m=float(cam_h),
        far_kerb_distance_m=float(D),
        far_kerb_y=float(kerb_y),
        crossing_midline=midline,
        anchors=anchors,
        ambient=float(ambient),
        ambient_bgr=tuple(float(ambient * t) for t in amb_tint),
        sun_xy=sun,
        crossing_blocked=crossing_blocked,
        distractors=distractors,
    )


def _vehicle_signal(alb, emi, u, top, s, rng, distractors):
    """A three-aspect vehicle signal (red/amber/green discs, one lit) with a backplate, ``s`` px per metre."""
    hw, hh = 0.35 * s, 1.0 * s
    _rect(alb, u - hw * 0.75, top - 0.05 * s, u + hw * 0.75, top + hh + 0.05 * s, (20, 20, 20))  # backplate
    _rect(alb, u - hw / 2, top, u + hw / 2, top + hh, (35, 35, 35))
    lit = int(rng.integers(3))
    hues = [rng.choice([rng.uniform(174, 180), rng.uniform(0, 5)]), rng.uniform(12, 22), rng.uniform(60, 90)]
    for j in range(3):
        cy = top + hh * (j + 0.5) / 3
        col = hsv_colour(hues[j], 230, 255)
        if j == lit:
            _disc(alb, u, cy, hw * 0.36, col)
            _disc(emi, u, cy, hw * 0.36, col)
        else:
            _disc(alb, u, cy, hw * 0.36, np.asarray(col, np.float32) * 0.12 + 15)
    distractors.append(("vehicle_signal", (u - hw * 0.75, top, u + hw * 0.75, top + hh)))


def clip_segment(p0, p1, width, height):
    """The part of segment p0-p1 inside the image (Liang-Barsky), as (x1, y1, x2, y2), or None."""
    x0, y0 = p0
    dx, dy = p1[0] - x0, p1[1] - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0), (dx, width - 1 - x0), (-dy, y0), (dy, height - 1 - y0)):
        if abs(p) < 1e-12:
            if q < 0:
                return None
            continue
        t = q / p
        if p < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
    if t0 > t1:
        return None
    return (float(x0 + t0 * dx), float(y0 + t0 * dy), float(x0 + t1 * dx), float(y0 + t1 * dy))


def hsv_colour(h, s, v) -> tuple[int, int, int]:
    """BGR uint8 colour from OpenCV HSV (h 0-180, s and v 0-255); pure Python, it is called per leaf."""
    hh = (round(float(h)) % 180) / 180.0
    ss = min(255.0, max(0.0, float(s))) / 255.0
    vv = min(255.0, max(0.0, float(v))) / 255.0
    r, g, b = colorsys.hsv_to_rgb(hh, ss, vv)
    return (round(b * 255), round(g * 255), round(r * 255))


_ONES = np.ones((1, 3), np.float32)


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels where two BGR layers differ in any channel (cv2, much faster than numpy's any over axis 2)."""
    return cv2.transform(cv2.absdiff(a, b), _ONES) > 0


def _draw_car(alb, emi, x0, y0, x1, y1, rng, lighting, distractors):
    """A car in side view between x0..x1, roof at y0, wheels touching y1; lights on the layers."""
    L, Hh = x1 - x0, y1 - y0
    body = hsv_colour(
        rng.uniform(0, 180), rng.choice([rng.uniform(0, 40), rng.uniform(120, 230)]), rng.uniform(40, 220)
    )
    heading = 1 if rng.random() < 0.5 else -1  # +1: front at the right
    belt = y0 + 0.45 * Hh
    _poly(
        alb,
        [
            (x0, y1 - 0.18 * Hh),
            (x0 + 0.02 * L, belt),
            (x1 - 0.02 * L, belt),
            (x1, y1 - 0.18 * Hh),
            (x1, y1 - 0.12 * Hh),
            (x0, y1 - 0.12 * Hh),
        ],
        body,
    )
    if heading > 0:
        cab = [(x0 + 0.12 * L, belt), (x0 + 0.25 * L, y0), (x0 + 0.62 * L, y0), (x0 + 0.78 * L, belt)]
    else:
        cab = [(x0 + 0.22 * L, belt), (x0 + 0.38 * L, y0), (x0 + 0.75 * L, y0), (x0 + 0.88 * L, belt)]
    _poly(alb, cab, body)
    inset = [
        (cab[0][0] + 0.03 * L, belt - 0.03 * Hh),
        (cab[1][0] + 0.02 * L, y0 + 0.08 * Hh),
        (cab[2][0] - 0.02 * L, y0 + 0.08 * Hh),
        (cab[3][0] - 0.03 * L, belt - 0.03 * Hh),
    ]
    _poly(alb, inset, (60, 50, 45))
    _rect(alb, x0, y1 - 0.16 * Hh, x1, y1 - 0.1 * Hh, np.asarray(body, np.float32) * 0.6)
    for wx in (x0 + 0.2 * L, x1 - 0.2 * L):
        _disc(alb, wx, y1 - 0.14 * Hh, 0.14 * Hh, (25, 25, 25))
        _disc(alb, wx, y1 - 0.14 * Hh, 0.07 * Hh, (150, 150, 150))
    rear_x = x0 if heading > 0 else x1 - 0.035 * L
    front_x = x1 - 0.035 * L if heading > 0 else x0
    tail = hsv_colour(rng.choice([rng.uniform(172, 180), rng.uniform(0, 6)]), 240, 230)
    ty0, ty1 = belt + 0.02 * Hh, belt + 0.14 * Hh
    _rect(alb, rear_x, ty0, rear_x + 0.035 * L, ty1, tail)
    braking = rng.random() < 0.5
    if lighting != "day" or braking:
        _rect(
            emi,
            rear_x,
            ty0,
            rear_x + 0.035 * L,
            ty1,
            np.asarray(tail, np.float32) * (1.0 if braking else 0.6),
        )
    if lighting != "day":
        _rect(emi, front_x, ty0, front_x + 0.035 * L, ty1, (200, 230, 245))
    distractors.append(("tail_light", (rear_x, ty0, rear_x + 0.035 * L, ty1)))
    distractors.append(("vehicle", (x0, y0, x1, y1)))


# ---------------------------------------------------------------------------------------------------------
# per-frame path


def composite(dst: np.ndarray, sprite_bgra: np.ndarray, x: float, y: float) -> None:
    """Alpha-blend ``sprite_bgra`` (straight alpha) onto BGR ``dst`` in place with its top-left at (x, y).

    Fractional positions shift the sprite by a sub-pixel amount (bilinear), so slow motion is smooth. Parts
    outside ``dst`` are clipped.
    """
    fx, fy = x - math.floor(x), y - math.floor(y)
    ix, iy = int(math.floor(x)), int(math.floor(y))
    spr = sprite_bgra
    if fx > 1e-3 or fy > 1e-3:
        h, w = spr.shape[:2]
        m = np.float32([[1, 0, fx], [0, 1, fy]])
        # premultiply so the bilinear shift does not drag dark colour from transparent pixels into the edge
        a = spr[..., 3:4].astype(np.float32) / 255.0
        pm = np.dstack([spr[..., :3].astype(np.float32) * a, a[..., 0] * 255.0])
        pm = cv2.warpAffine(pm, m, (w + 1, h + 1), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        a2 = pm[..., 3:4] / 255.0
        rgb = np.where(a2 > 1e-4, pm[..., :3] / np.maximum(a2, 1e-4), 0)
        spr = np.dstack([np.clip(rgb, 0, 255), pm[..., 3]]).astype(np.uint8)
    H, W = dst.shape[:2]
    h, w = spr.shape[:2]
    x0, y0 = max(0, ix), max(0, iy)
    x1, y1 = min(W, ix + w), min(H, iy + h)
    if x1 <= x0 or y1 <= y0:
        return
    s = spr[y0 - iy : y1 - iy, x0 - ix : x1 - ix]
    d = dst[y0:y1, x0:x1]
    a = s[..., 3:4].astype(np.uint16)
    blended = (s[..., :3].astype(np.uint16) * a + d.astype(np.uint16) * (255 - a) + 127) // 255
    d[:] = blended.astype(np.uint8)


_CAMERA = {
    # noise sigma (grey levels), exposure range (log2 stops), white-balance spread
    "day": (2.5, (-0.35, 0.3), 0.06),
    "dusk": (4.5, (-0.2, 0.5), 0.09),
    "night": (7.0, (0.0, 0.8), 0.12),
}


def _glare_layer(width, height, xy, strength, rng):
    """Veiling glare, a starburst and ghost reflections along the line through the image centre."""
    W, H = width, height
    sx, sy = xy
    layer = np.zeros((H // 2, W // 2, 3), np.float32)
    cx, cy = sx / 2, sy / 2
    yy, xx = np.ogrid[: H // 2, : W // 2]
    r = np.sqrt((xx - cx) ** 2 + (yy - cy) ** 2)
    layer += (np.exp(-r / (0.25 * W / 2)) * 120 * strength)[..., None] * np.array(
        [0.85, 0.95, 1.0], np.float32
    )
    n_rays = int(rng.integers(4, 8))
    ang0 = rng.uniform(0, np.pi)
    for i in range(n_rays):
        ang = ang0 + np.pi * i / n_rays
        dx, dy = math.cos(ang) * W, math.sin(ang) * W
        cv2.line(
            layer,
            (int(cx - dx), int(cy - dy)),
            (int(cx + dx), int(cy + dy)),
            (60 * strength,) * 3,
            2,
            cv2.LINE_AA,
        )
    centre = np.array([W / 4, H / 4])
    for t in rng.uniform(0.3, 1.8, int(rng.integers(2, 5))):
        g = np.array([cx, cy]) + (centre - np.array([cx, cy])) * t * 2
        col = tuple(float(v) for v in rng.uniform(10, 40, 3) * strength)
        cv2.circle(layer, (int(g[0]), int(g[1])), int(rng.uniform(0.02, 0.07) * W / 2), col, -1, cv2.LINE_AA)
    layer = cv2.GaussianBlur(layer, (0, 0), 2.0)
    return cv2.resize(layer, (W, H), interpolation=cv2.INTER_LINEAR)


class CameraModel:
    """A camera whose per-frame cost is a few ms at 1080p: everything random is drawn once here.

    ``apply(img, frame_index)`` applies exposure and white balance as one lookup table per channel, adds
    sensor noise from a few precomputed noise fields (cycled by frame index with a per-frame offset) and an
    optional precomputed lens-glare layer. ``glare_xy`` puts glare at a light source (e.g. ``Street.sun_xy``);
    ``glare=None`` decides by chance (backlit scenes get glare when ``glare_xy`` is given).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        lighting: str = "day",
        width: int = 1920,
        height: int = 1080,
        *,
        glare: bool | None = None,
        glare_xy: tuple[float, float] | None = None,
        noise_scale: float = 1.0,
        n_noise_fields: int = 4,
    ):
        if lighting not in LIGHTINGS:
            raise ValueError(f"lighting must be one of {LIGHTINGS}, not {lighting!r}")
        sigma, (ev_lo, ev_hi), wb = _CAMERA[lighting]
        self.width, self.height = int(width), int(height)
        self.exposure = float(2 ** rng.uniform(ev_lo, ev_hi))
        gains = np.exp(rng.normal(0, wb, 3))
        gains /= gains.mean()
        self.wb_gains = gains.astype(np.float32)
        gamma = rng.uniform(0.9, 1.1)
        x = np.arange(256, dtype=np.float32) / 255.0
        luts = []
        for g in self.wb_gains:
            y = x * g * self.exposure
            knee = 0.75  # highlights roll off instead of clipping hard when the exposure is pushed
            y = np.where(y < knee, y, knee + (1 - knee) * (1 - np.exp(-(y - knee) / (1 - knee))))
            y = np.clip(y, 0, 1) ** gamma
            luts.append(np.round(y * 255).astype(np.uint8))
        self.lut = np.stack(luts, axis=1).reshape(256, 1, 3)
        self.noise_sigma = float(sigma * noise_scale * rng.uniform(0.6, 1.4))
        # noise fields stored as (positive, negative) parts for saturating cv2.add / cv2.subtract
        self._noise = []
        for _ in range(n_noise_fields if self.noise_sigma > 0 else 0):
            n = rng.standard_normal((self.height, self.width, 1), dtype=np.float32) * self.noise_sigma
            n = n + rng.standard_normal((self.height, self.width, 3), dtype=np.float32) * (
                self.noise_sigma * 0.35
            )
            n = np.rint(n)
            self._noise.append((np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8)))
        if glare is None:
            glare = glare_xy is not None or rng.random() < 0.1
        self.glare = None
        if glare:
            xy = (
                glare_xy
                if glare_xy is not None
                else (rng.uniform(0, self.width), rng.uniform(0, self.height * 0.4))
            )
            self.glare = np.clip(
                _glare_layer(self.width, self.height, xy, rng.uniform(0.5, 1.0), rng), 0, 255
            ).astype(np.uint8)
            # fold the glare into the positive noise fields: one saturating add per frame instead of two
            self._noise = [(cv2.add(pos, self.glare), neg) for pos, neg in self._noise]

    def apply(self, img: np.ndarray, frame_index: int = 0) -> np.ndarray:
        """A new image: exposure/white balance, glare, noise. ``img`` must be ``height x width`` BGR uint8."""
        if img.shape[:2] != (self.height, self.width):
            raise ValueError(
                f"CameraModel is {self.width}x{self.height}, image is {img.shape[1]}x{img.shape[0]}"
            )
        out = cv2.LUT(img, self.lut)
        if self.glare is not None and not self._noise:
            cv2.add(out, self.glare, dst=out)
        if self._noise:
            pos, neg = self._noise[frame_index % len(self._noise)]
            cv2.add(out, pos, dst=out)
            cv2.subtract(out, neg, dst=out)
        return out


def apply_camera(
    img: np.ndarray,
    rng: np.random.Generator,
    lighting: str = "day",
    *,
    glare: bool | None = None,
    glare_xy: tuple[float, float] | None = None,
    jpeg_quality: int | None = -1,
    noise_scale: float = 1.0,
    blur_sigma: float | None = None,
) -> np.ndarray:
    """One still through a random camera: exposure, white balance, optional glare, sensor noise, optional
    optical blur and JPEG artefacts. ``jpeg_quality=-1`` draws a quality (35-95) or none by chance;
    ``None`` disables it. Returns a new image."""
    h, w = img.shape[:2]
    # a still needs one noise draw, so skip CameraModel's precomputed fields and add the noise directly
    cam = CameraModel(rng, lighting, w, h, glare=glare, glare_xy=glare_xy, noise_scale=0.0, n_noise_fields=0)
    sigma = _CAMERA[lighting][0] * noise_scale * rng.uniform(0.6, 1.4)
    if blur_sigma is None:
        blur_sigma = rng.uniform(0, 0.9) if rng.random() < 0.5 else 0.0
    if blur_sigma > 0.05:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
    out = cam.apply(img)
    if sigma > 0:
        luma = rng.standard_normal((h, w, 1), dtype=np.float32) * sigma
        chroma = rng.standard_normal((max(1, h // 2), max(1, w // 2), 3), dtype=np.float32) * (sigma * 0.5)
        noisy = out.astype(np.float32) + luma + cv2.resize(chroma, (w, h), interpolation=cv2.INTER_LINEAR)
        out = np.clip(noisy, 0, 255).astype(np.uint8)
    if jpeg_quality == -1:
        jpeg_quality = int(rng.integers(35, 96)) if rng.random() < 0.6 else None
    if jpeg_quality:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        if ok:
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    return out
