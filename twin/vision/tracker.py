"""The tip tracker: two images -> the black tip ball's centre in the base frame -> (theta, phi).

Hardware-agnostic: it takes the arrays ``cv2.VideoCapture`` or :class:`~twin.vision.render.
StereoRenderer` deliver (BGR or grey ``uint8``) and a :class:`~twin.vision.calibration.
RigCalibration`, and runs unchanged on the twin and on the rig.

Per view:

1. Background level = median of the frame (the white backdrop fills it), so thresholds follow
   exposure and gain changes; dark = below ``dark_fraction`` of it; connected components.
2. Components on the black base clamp (its box projected with the calibration) and on the
   identity marks are set aside; the identity marks also prove the views are not swapped.
3. Each remaining blob of plausible size gets a sub-pixel silhouette: rays are cast from its centre
   and the outermost crossing of the half level between the local background and the blob's dark
   level is interpolated along each ray (background subtraction, so gain does not bias it).
4. The silhouette of a sphere is a circular cone of rays around the ray to its centre: with unit
   ray directions d_i, ``d_i . c = cos(beta)`` for all i, a linear least-squares problem in
   ``c / cos(beta)``. This is exact under perspective, so the centre ray needs no ellipse
   correction. The white catheter body can only hide part of the ball, which moves silhouette
   points inwards, so points inside the cone by more than a tolerance are rejected and the fit is
   repeated (one-sided robust fit); the remaining arc must cover ``min_arc_deg``.

Then every pair of blobs (one per view) is triangulated (least squares on the two centre rays),
gated on the reprojection error, on the ball size seen at the triangulated distance (cone angle
``beta`` against ``asin(R / distance)``) and on the workspace (distance from the base); no
consistent pair -> invalid, several far-apart consistent pairs -> invalid ("ambiguous blobs")
unless the previous valid measurement singles one out. The result is never NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from twin.errors import InvalidInput, InvalidParameter, UnknownName
from twin.kinematics import tip_to_bend
from twin.measurement import TipMeasurement
from twin.params import CAMERA_NAMES
from twin.vision.calibration import CameraCalibration, RigCalibration

__all__ = ["TrackerConfig", "TipTracker", "ViewBlob", "to_grey"]


@dataclass(frozen=True)
class TrackerConfig:
    """Thresholds of the tracker (pixels refer to the calibrated image size).

    Attributes:
        dark_fraction: a pixel is dark below this fraction of the background level (low enough
            that the white body, grey where its side is seen at a grazing angle, stays out).
        edge_level: the silhouette lies where the intensity crosses ``dark + edge_level *
            (background - dark)`` (a uniform radial offset does not move the fitted centre).
        min_background_dn: frames whose background is darker than this are rejected (no light).
        n_rays: rays cast per blob for the silhouette.
        inner_tolerance_px: silhouette points this far inside the fitted cone are occluded.
        outer_tolerance_px: points this far outside it are outliers (noise, touching clutter).
        min_arc_deg: visible silhouette arc needed to accept a view.
        min_inlier_fraction: fraction of rays that must lie on the fitted silhouette.
        size_tolerance: allowed relative error of the ball's apparent size at its distance.
        max_reprojection_px: gate on the RMS reprojection error of the triangulated centre.
        workspace_chord_range: allowed base-to-tip distance as fractions of the tube length.
        ambiguity_m: two consistent candidates farther apart than this are ambiguous.
        previous_gate_m: with a previous valid tip, a candidate this close to it wins ties.
    """

    dark_fraction: float = 0.3
    edge_level: float = 0.3
    min_background_dn: float = 40.0
    n_rays: int = 48
    inner_tolerance_px: float = 0.4
    outer_tolerance_px: float = 1.0
    min_arc_deg: float = 150.0
    min_inlier_fraction: float = 0.35
    size_tolerance: float = 0.3
    max_reprojection_px: float = 1.5
    workspace_chord_range: tuple[float, float] = (0.4, 1.05)
    ambiguity_m: float = 2e-3
    previous_gate_m: float = 10e-3

    def __post_init__(self) -> None:
        if not 0.05 <= self.dark_fraction <= 0.95:
            raise InvalidParameter(f"dark_fraction = {self.dark_fraction}; allowed [0.05, 0.95]")
        if not 12 <= self.n_rays <= 720:
            raise InvalidParameter(f"n_rays = {self.n_rays}; allowed [12, 720]")
        if not 0 < self.min_arc_deg <= 360:
            raise InvalidParameter(f"min_arc_deg = {self.min_arc_deg}; allowed (0, 360]")
        if self.max_reprojection_px <= 0:
            raise InvalidParameter(f"max_reprojection_px = {self.max_reprojection_px}; must be > 0")


@dataclass(frozen=True)
class ViewBlob:
    """A blob's fitted silhouette in one view."""

    uv: tuple[float, float]
    """Pixel of the centre ray (undistorted model projected with K and the distortion)."""
    ray_cam: NDArray[np.float64]
    """Unit direction of the centre ray in camera coordinates."""
    beta_rad: float
    """Half-angle of the silhouette cone."""
    arc_deg: float
    inlier_fraction: float
    area_px: int


def to_grey(image: Any) -> NDArray[np.uint8]:
    """A 2-D ``uint8`` grey image from BGR/BGRA/grey input; anything else is InvalidInput."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        if img.dtype.kind == "f" and img.size and np.all(np.isfinite(img)):
            img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        else:
            raise InvalidInput(f"image dtype {img.dtype}: expected uint8 (BGR or grey)")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3 and img.shape[2] == 3:
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    if img.ndim == 3 and img.shape[2] == 4:
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY), dtype=np.uint8)
    if img.ndim != 2:
        raise InvalidInput(f"image shape {img.shape}: expected H x W (grey) or H x W x 3 (BGR)")
    return img


class TipTracker:
    """Measures the tip ball from the two rig views.

    Args:
        calibration: both cameras and the scene facts (marker size, tube length, base box).
        config: thresholds; the defaults suit 640x480 webcams at the rig distance.
    """

    def __init__(self, calibration: RigCalibration, config: TrackerConfig | None = None) -> None:
        self.calibration = calibration
        self.config = config or TrackerConfig()
        self.radius_m = calibration.marker_diameter_m / 2.0
        cfg = self.config
        angles = np.linspace(0.0, 2.0 * np.pi, cfg.n_rays, endpoint=False)
        self._dirs = np.column_stack([np.cos(angles), np.sin(angles)]).astype(np.float32)
        self._views = {c.name: _ViewGeometry(c, calibration) for c in calibration.cameras}

    # ------------------------------------------------------------------ public

    def measure(
        self,
        images: Mapping[str, Any] | Sequence[Any],
        t_s: float = 0.0,
        previous: TipMeasurement | None = None,
    ) -> TipMeasurement:
        """One tip measurement from a pair of images (``{cam_xz: A, cam_yz: B}`` or ``(A, B)``).

        Wrong image sizes, types or camera names raise :class:`InvalidInput` /
        :class:`UnknownName`; everything the images themselves can do wrong (no tip, clutter,
        occlusion, swapped views, bad exposure) gives ``valid=False`` with a reason.
        """
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise InvalidInput(f"t_s = {t_s!r}: must be finite")
        greys = self._greys(images)
        blobs: dict[str, list[ViewBlob]] = {}
        marks: dict[str, tuple[bool, bool]] = {}
        for name in CAMERA_NAMES:
            result = self._view(name, greys[name])
            if isinstance(result, str):
                return TipMeasurement.invalid(t_s, result)
            blobs[name], marks[name] = result
        swap = self._identity_problem(marks)
        if swap:
            return TipMeasurement.invalid(t_s, swap)
        pixels = {n: b[0].uv for n, b in blobs.items() if len(b) == 1}
        for name in CAMERA_NAMES:
            if not blobs[name]:
                return TipMeasurement.invalid(
                    t_s, f"no tip: no ball-shaped blob in {name}", **pixels
                )
        return self._pair(blobs, t_s, previous, pixels)

    def view_blobs(self, name: str, image: Any) -> list[ViewBlob]:
        """The ball-shaped blobs of one view (base and identity marks excluded); [] if none."""
        cam = self.calibration.camera(name)
        g = to_grey(image)
        if g.shape != (cam.height, cam.width):
            raise InvalidInput(
                f"{name} image is {g.shape[1]}x{g.shape[0]}; the calibration expects "
                f"{cam.width}x{cam.height}"
            )
        result = self._view(name, g)
        return [] if isinstance(result, str) else result[0]

    # ------------------------------------------------------------------ per view

    def _greys(self, images: Mapping[str, Any] | Sequence[Any]) -> dict[str, NDArray[np.uint8]]:
        if isinstance(images, Mapping):
            unknown = sorted(set(images) - set(CAMERA_NAMES))
            if unknown:
                raise UnknownName(
                    f"unknown camera(s) {', '.join(map(str, unknown))}; "
                    f"expected {', '.join(CAMERA_NAMES)}"
                )
            missing = [n for n in CAMERA_NAMES if n not in images]
            if missing:
                raise InvalidInput(f"images lack camera(s) {', '.join(missing)}")
            seq = [images[n] for n in CAMERA_NAMES]
        else:
            seq = list(images)
            if len(seq) != 2:
                raise InvalidInput(f"expected an image pair (cam_xz, cam_yz), got {len(seq)} items")
        out = {}
        for name, img in zip(CAMERA_NAMES, seq, strict=True):
            g = to_grey(img)
            cam = self.calibration.camera(name)
            if g.shape != (cam.height, cam.width):
                raise InvalidInput(
                    f"{name} image is {g.shape[1]}x{g.shape[0]}; the calibration expects "
                    f"{cam.width}x{cam.height}"
                )
            out[name] = g
        return out

    def _view(
        self, name: str, grey: NDArray[np.uint8]
    ) -> tuple[list[ViewBlob], tuple[bool, bool]] | str:
        cfg = self.config
        geo = self._views[name]
        bg = float(np.median(grey[::4, ::4]))
        if bg < cfg.min_background_dn:
            return f"no tip: {name} too dark (background {bg:.0f} DN < {cfg.min_background_dn:.0f})"
        thr = cfg.dark_fraction * bg
        _, mask = cv2.threshold(grey, thr, 255, cv2.THRESH_BINARY_INV)
        # external contours: 20x faster than connected-component labelling of the whole frame
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        own_mark = False
        foreign_mark = False
        candidates = []
        for k, cnt in enumerate(contours):
            x, y, w, h = cv2.boundingRect(cnt)
            cu, cv_ = x + 0.5 * (w - 1), y + 0.5 * (h - 1)
            if geo.in_base(cu, cv_):
                continue
            if geo.near_mark(cu, cv_, geo.own_marks):
                own_mark = True
                continue
            if geo.near_mark(cu, cv_, geo.foreign_marks):
                foreign_mark = True
                continue
            if max(w, h) > 3.0 * geo.r_max_px + 3 or min(w, h) < 2:
                continue
            if w * h < geo.min_area:
                continue
            candidates.append((k, x, y, w, h))
        if len(candidates) > 8:
            return f"ambiguous blobs: {len(candidates)} dark blobs in {name}"
        blobs = []
        for k, x, y, w, h in candidates:
            blob = self._fit_blob(grey, np.asarray(mask), contours, k, (x, y, w, h), bg, geo)
            if blob is not None:
                blobs.append(blob)
        return blobs, (own_mark, foreign_mark)

    def _identity_problem(self, marks: Mapping[str, tuple[bool, bool]]) -> str:
        if not all(self._views[n].own_marks.size for n in CAMERA_NAMES):
            return ""  # this rig has no identity marks
        own = [marks[n][0] for n in CAMERA_NAMES]
        foreign = [marks[n][1] for n in CAMERA_NAMES]
        if all(own):
            return ""
        if any(foreign):
            return "inconsistent: identity marks show the cam_xz and cam_yz images swapped"
        missing = [n for n, ok in zip(CAMERA_NAMES, own, strict=True) if not ok]
        return f"inconsistent: identity mark not seen in {', '.join(missing)} (wrong camera?)"

    def _fit_blob(
        self,
        grey: NDArray[np.uint8],
        mask: NDArray[np.uint8],
        contours: Sequence[Any],
        index: int,
        box: tuple[int, int, int, int],
        bg: float,
        geo: _ViewGeometry,
    ) -> ViewBlob | None:
        x, y, w, h = box
        pad = 4
        H, W = grey.shape
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + w + pad, W), min(y + h + pad, H)
        win = grey[y0:y1, x0:x1].astype(np.float32)
        dark_win = mask[y0:y1, x0:x1] > 0
        inside_u8 = np.zeros(dark_win.shape, dtype=np.uint8)
        cv2.drawContours(inside_u8, contours, index, 1, thickness=-1, offset=(-x0, -y0))
        inside = (inside_u8 > 0) & dark_win
        area = int(np.count_nonzero(inside))
        if not geo.min_area <= area <= geo.max_area:
            return None
        ring = ~dark_win
        local_bg = float(np.median(win[ring])) if np.any(ring) else bg
        others = dark_win & ~inside
        if np.any(others):  # neighbouring dark blobs must not capture the rays
            win[others] = local_bg
        dark = float(np.percentile(win[inside], 10))
        ys, xs = np.nonzero(inside)
        centroid = (float(xs.mean()) + x0, float(ys.mean()) + y0)
        r_max = 0.5 * math.hypot(w, h) + 3.0
        step = 0.25
        radii = np.arange(0.0, r_max + step, step, dtype=np.float32)
        centre = np.array([centroid[0] - x0, centroid[1] - y0], dtype=np.float32)
        pts = None
        for _ in range(2):  # second pass casts from the fitted centre: rays normal to the edge
            edge = self._edge_points(win, centre, radii, step, dark, local_bg)
            if edge.shape[0] < 8:
                return None
            edge_px = edge + np.array([x0, y0], dtype=np.float32)
            fit = self._fit_cone(edge_px, geo)
            if fit is None:
                return None
            c_ray, beta, keep, pts = fit
            uv = geo.ray_to_pixel(c_ray)
            centre = np.array([uv[0] - x0, uv[1] - y0], dtype=np.float32)
            if not (0 <= centre[0] < win.shape[1] and 0 <= centre[1] < win.shape[0]):
                return None
        if pts is None:
            return None
        inl = pts[keep]
        ang = np.sort(np.arctan2(inl[:, 1] - uv[1], inl[:, 0] - uv[0]))
        gaps = np.diff(np.concatenate([ang, ang[:1] + 2.0 * np.pi]))
        arc = 360.0 - math.degrees(float(gaps.max()))
        frac = float(keep.mean())
        return ViewBlob(
            uv=(float(uv[0]), float(uv[1])),
            ray_cam=c_ray,
            beta_rad=beta,
            arc_deg=arc,
            inlier_fraction=frac,
            area_px=area,
        )

    def _edge_points(
        self,
        win: NDArray[np.float32],
        centre: NDArray[np.float32],
        radii: NDArray[np.float32],
        step: float,
        dark: float,
        bg: float,
    ) -> NDArray[np.float32]:
        """Outermost dark -> bright edge along each ray (N x 2, window coordinates).

        The edge is where the profile crosses ``dark + edge_level * (outside - dark)``, with
        ``outside`` the brightest value within 1.5 px beyond the ball on that ray: the same
        fraction of the step on every ray, whether the ball meets the white backdrop or the
        grey side of the catheter body, so the silhouette is not pushed towards the body.
        """
        lvl = self.config.edge_level
        d = self._dirs
        mapx = centre[0] + d[:, 0:1] * radii[None, :]
        mapy = centre[1] + d[:, 1:2] * radii[None, :]
        prof = cv2.remap(
            win,
            mapx.astype(np.float32),
            mapy.astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        n = prof.shape[1]
        below = prof < np.float32(dark + lvl * (bg - dark))
        last = n - 1 - np.argmax(below[:, ::-1], axis=1)
        ok = below.any(axis=1) & (last < n - 1)
        k = max(1, int(round(1.5 / step)))
        idx = np.minimum(last[:, None] + np.arange(1, k + 1)[None, :], n - 1)
        outside = np.take_along_axis(prof, idx, axis=1).max(axis=1)
        level = dark + lvl * (outside - dark)
        below_i = (prof < level[:, None]) & (np.arange(n)[None, :] <= (last + k)[:, None])
        last_i = n - 1 - np.argmax(below_i[:, ::-1], axis=1)
        ok &= below_i.any(axis=1) & (last_i < n - 1) & (outside - dark > 0.25 * (bg - dark))
        rows = np.nonzero(ok)[0]
        j = last_i[rows]
        v0 = prof[rows, j]
        v1 = prof[rows, j + 1]
        frac = np.clip((level[rows] - v0) / np.maximum(v1 - v0, 1e-6), 0.0, 1.0)
        r = radii[j] + frac * step
        return np.column_stack([centre[0] + d[rows, 0] * r, centre[1] + d[rows, 1] * r]).astype(
            np.float32
        )

    def _fit_cone(
        self, edge_px: NDArray[np.float32], geo: _ViewGeometry
    ) -> tuple[NDArray[np.float64], float, NDArray[np.bool_], NDArray[np.float32]] | None:
        """Silhouette cone ``d . c = cos(beta)`` through the edge rays, one-sided robust."""
        cfg = self.config
        rays = geo.pixel_rays(edge_px)
        keep = np.ones(len(rays), dtype=bool)
        f = geo.focal_px
        c_ray: NDArray[np.float64] = np.zeros(3)
        beta = 0.0
        for _ in range(6):
            if keep.sum() < 6:
                return None
            sol, *_ = np.linalg.lstsq(rays[keep], np.ones(int(keep.sum())), rcond=None)
            norm = float(np.linalg.norm(sol))
            if not math.isfinite(norm) or norm <= 1.0:
                return None
            c_ray = np.asarray(sol / norm, dtype=float)
            beta = math.acos(min(1.0, 1.0 / norm))
            ang = np.arccos(np.clip(rays @ c_ray, -1.0, 1.0))
            resid_px = (ang - beta) * f
            new = (resid_px > -cfg.inner_tolerance_px) & (resid_px < cfg.outer_tolerance_px)
            if np.array_equal(new, keep):
                break
            keep = new
        if keep.mean() < cfg.min_inlier_fraction or keep.sum() < 6:
            return None
        return c_ray, beta, keep, edge_px

    # ------------------------------------------------------------------ pairing

    def _pair(
        self,
        blobs: Mapping[str, list[ViewBlob]],
        t_s: float,
        previous: TipMeasurement | None,
        pixels: dict[str, tuple[float, float]],
    ) -> TipMeasurement:
        cfg = self.config
        L = self.calibration.tube_length_m
        lo, hi = cfg.workspace_chord_range
        good: list[tuple[float, NDArray[np.float64], ViewBlob, ViewBlob]] = []
        reasons: list[str] = []
        va, vb = (self._views[n] for n in CAMERA_NAMES)
        for a in blobs[CAMERA_NAMES[0]]:
            for b in blobs[CAMERA_NAMES[1]]:
                X = _triangulate([va.ray_world(a.ray_cam), vb.ray_world(b.ray_cam)], [va.C, vb.C])
                if X is None or va.cam.depth(X) <= 0 or vb.cam.depth(X) <= 0:
                    reasons.append("inconsistent: rays do not meet in front of both cameras")
                    continue
                err = math.sqrt(0.5 * (va.reprojection_sq(X, a.uv) + vb.reprojection_sq(X, b.uv)))
                if err > cfg.max_reprojection_px:
                    reasons.append(f"reprojection: {err:.2f} px > {cfg.max_reprojection_px} px")
                    continue
                size_bad = [
                    geo.cam.name
                    for geo, blob in ((va, a), (vb, b))
                    if abs(blob.beta_rad / geo.expected_beta(X, self.radius_m) - 1.0)
                    > cfg.size_tolerance
                ]
                if size_bad:
                    reasons.append(
                        f"inconsistent: blob size in {', '.join(size_bad)} does not match a "
                        f"{2e3 * self.radius_m:.1f} mm ball at its distance"
                    )
                    continue
                chord = float(np.linalg.norm(X))
                if not lo * L <= chord <= hi * L:
                    reasons.append(
                        f"inconsistent: point {chord * 1e3:.1f} mm from the base, outside the "
                        f"workspace [{lo * L * 1e3:.0f}, {hi * L * 1e3:.0f}] mm"
                    )
                    continue
                short = [
                    geo.cam.name
                    for geo, blob in ((va, a), (vb, b))
                    if blob.arc_deg < cfg.min_arc_deg
                ]
                if short:
                    reasons.append(f"occluded: only part of the ball visible in {', '.join(short)}")
                    continue
                good.append((err, X, a, b))
        if not good:
            reason = _most_telling(reasons) or "no tip: no consistent blob pair"
            return TipMeasurement.invalid(t_s, reason, **pixels)
        good.sort(key=lambda g: g[0])
        best = good[0]
        rivals = [g for g in good[1:] if np.linalg.norm(g[1] - best[1]) > cfg.ambiguity_m]
        if rivals:
            if previous is not None and previous.valid:
                prev = previous.tip
                ranked = sorted(good, key=lambda g: float(np.linalg.norm(g[1] - prev)))
                d0 = float(np.linalg.norm(ranked[0][1] - prev))
                d1 = float(np.linalg.norm(ranked[1][1] - prev))
                if d0 <= cfg.previous_gate_m and d1 > 2.0 * cfg.previous_gate_m:
                    best = ranked[0]
                    rivals = []
            if rivals:
                return TipMeasurement.invalid(
                    t_s, f"ambiguous blobs: {len(rivals) + 1} consistent tip candidates", **pixels
                )
        err, X, a, b = best
        theta, phi = tip_to_bend(X, L)
        values = [*X.tolist(), float(theta), float(phi), err]
        if not all(math.isfinite(v) for v in values):
            return TipMeasurement.invalid(t_s, "non-finite", **pixels)
        return TipMeasurement(
            t_s=t_s,
            valid=True,
            tip_m=(float(X[0]), float(X[1]), float(X[2])),
            theta_rad=float(theta),
            phi_rad=float(phi),
            reprojection_px=float(err),
            reason="",
            pixels={CAMERA_NAMES[0]: a.uv, CAMERA_NAMES[1]: b.uv},
        )


_REASON_ORDER = ("occluded", "inconsistent", "reprojection")


def _most_telling(reasons: Sequence[str]) -> str:
    """The reason of the pair that got furthest through the gates."""
    for key in _REASON_ORDER:
        for r in reasons:
            if r.startswith(key):
                return r
    return reasons[0] if reasons else ""


def _triangulate(
    dirs: Sequence[NDArray[np.float64]], centres: Sequence[NDArray[np.float64]]
) -> NDArray[np.float64] | None:
    """Least-squares intersection of rays ``C + s d``: sum (I - d d^T)(X - C) = 0."""
    A = np.zeros((3, 3))
    rhs = np.zeros(3)
    for d, c in zip(dirs, centres, strict=True):
        m = np.eye(3) - np.outer(d, d)
        A += m
        rhs += m @ c
    if np.linalg.cond(A) > 1e8:
        return None
    return np.asarray(np.linalg.solve(A, rhs), dtype=float)


class _ViewGeometry:
    """Per-camera constants: base region, identity marks, size range, ray conversions."""

    def __init__(self, cam: CameraCalibration, calib: RigCalibration) -> None:
        self.cam = cam
        self.C = cam.position_m
        self.focal_px = float(0.5 * (cam.K[0, 0] + cam.K[1, 1]))
        self._kinv = np.linalg.inv(cam.K)
        self._rt = cam.R.T
        L = calib.tube_length_m
        R = calib.marker_diameter_m / 2.0
        if calib.base_box_m is not None:
            lo, hi = np.asarray(calib.base_box_m[0]), np.asarray(calib.base_box_m[1])
            corners = np.array(
                [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            )
            uv = cam.project(corners)
            margin = 4.0
            self.base_rect: tuple[float, float, float, float] | None = (
                float(uv[:, 0].min() - margin),
                float(uv[:, 1].min() - margin),
                float(uv[:, 0].max() + margin),
                float(uv[:, 1].max() + margin),
            )
        else:
            self.base_rect = None
        self.own_marks = np.asarray(calib.id_marks.get(cam.name, ()), dtype=float).reshape(-1, 3)
        others = [m for n, ms in calib.id_marks.items() if n != cam.name for m in ms]
        self.foreign_marks = np.asarray(others, dtype=float).reshape(-1, 3)
        # apparent ball radius over the workspace: depths of the base +- the tube length
        z0 = float(cam.depth(np.zeros(3)))
        z_near, z_far = max(z0 - 1.2 * L, 0.2 * z0), z0 + 1.2 * L
        self.r_max_px = self.focal_px * R / z_near
        r_min_px = self.focal_px * R / z_far
        self.min_area = max(3.0, 0.15 * math.pi * r_min_px**2)
        self.max_area = 2.5 * math.pi * (self.r_max_px + 1.5) ** 2

    def in_base(self, u: float, v: float) -> bool:
        r = self.base_rect
        return r is not None and r[0] <= u <= r[2] and r[1] <= v <= r[3]

    @staticmethod
    def near_mark(u: float, v: float, marks: NDArray[np.float64]) -> bool:
        if marks.size == 0:
            return False
        d = np.hypot(marks[:, 0] - u, marks[:, 1] - v)
        return bool(np.any(d <= 1.5 * marks[:, 2] + 3.0))

    def pixel_rays(self, px: NDArray[np.float32]) -> NDArray[np.float64]:
        """Unit camera-frame rays (N x 3) through pixels (N x 2), undistorted."""
        if self.cam.has_distortion:
            n = self.cam.normalise(px.astype(np.float64))
            h = np.column_stack([n, np.ones(len(n))])
        else:
            h = np.column_stack([px.astype(np.float64), np.ones(len(px))]) @ self._kinv.T
        return h / np.linalg.norm(h, axis=1, keepdims=True)

    def ray_to_pixel(self, ray: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.cam.has_distortion:
            world_pt = self._rt @ (ray - self.cam.t)  # a point on the ray, in the world frame
            return self.cam.project(world_pt)
        p = self.cam.K @ ray
        return p[:2] / p[2]

    def ray_world(self, ray: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._rt @ ray

    def reprojection_sq(self, X: NDArray[np.float64], uv: tuple[float, float]) -> float:
        p = self.cam.project(X)
        return float((p[0] - uv[0]) ** 2 + (p[1] - uv[1]) ** 2)

    def expected_beta(self, X: NDArray[np.float64], radius_m: float) -> float:
        dist = float(np.linalg.norm(X - self.C))
        return math.asin(min(1.0, radius_m / max(dist, radius_m)))
