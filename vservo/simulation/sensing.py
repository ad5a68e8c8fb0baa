"""Realistic sensing and actuation: the seeded measurement layer and the motor model.

Everything here is **off by default**; with every option off the
:class:`~vservo.simulation.runner.CascadeRunner` runs the ideal cascade and results are
bit-identical to
a run without these options.

Measurement (per camera frame, never inside an ODE right-hand side)
------------------------------------------------------------------
A sphere sensor (:class:`~vservo.simulation.sensors.SphereSensor`) turns the true target position
``p_b`` (and velocity) into what a tracker would report at one camera frame:

1. **features** — the on-axis law (7) ``a_c = (β z_c)^−2`` with the centroid at the projected
   centre (``projection="law7"``, the paper), or the **exact projection** of the sphere
   (``projection="exact"``): for the sphere centre ``C = (X, Y, Z)`` in camera coordinates,
   ``d = ‖C‖``, radius ``r``, the image is an ellipse with

       area  = π fα_x fα_y r² sqrt(d² − r²) / (Z² − r²)^{3/2}          [px²]
       centre = O_c + diag(fα_x, fα_y) (X, Y) Z / (Z² − r²)           [px]

   (the cone of half-angle ``asin(r/d)`` around ``C`` cut by the image plane). Off axis the
   area grows as ``d / Z`` ≈ 1/cos θ (6.6 % at x_c = 214 px, docs/math.md §1); on axis it is law
   (7) up to ``Z²/(Z² − r²)``. Or the **image pipeline** (``image_pipeline=True``): render
   that sphere into a binary image on the camera's pixel grid (``camera.image_bounds``, pixel
   centres at ``x_min + i + ½``; only the blob's bounding box is rasterized, with
   ``supersample``² samples per pixel, thresholded at ½ coverage), then take the centroid and
   area from the image moments ``m00, m10, m01`` — the features and quantization a real blob
   tracker gives.
2. **noise** — ``x, y += pixel_noise · N(0, 1)`` [px], ``a *= 1 + area_noise · N(0, 1)``;
   **outliers**: with probability ``outlier_probability`` per frame, the centroid gets an
   extra ``outlier_scale · N(0, 1)`` [px] per axis (a contaminated-Gaussian, heavy-tailed
   mixture).
3. **quantization** — ``x, y`` rounded to a grid of ``quantize`` px, ``a`` to ``quantize²``.

The area rate given to the controller (``area_rate``): ``"measured"`` (default, the paper's
Remark 4: the exact ``ȧ_c`` of the projection model at the frame's capture time, sampled,
held and delayed like the features, not noised), or ``"filtered"``: the digital dirty
derivative of the *measured* area, ``w_{k+1} = w_k + T_c (a_m − w_k)/T_f``,
``ȧ̂ = (a_m − w_k)/T_f`` (a filter state of the controller computer, updated at the controller
rate ``1/T_c``; needs ``T_c < 2 T_f``). ``"model"`` (ȧ_c from the controller's own estimate)
is not offered: it needs a controller-specific hook (docs/math.md §4).

All random draws come from one ``numpy.random.Generator(PCG64(seed))`` created per run, five
standard normals and one uniform per frame in a fixed order, so a run is repeatable and runs
with different noise levels share their draws.

Actuation (the plant's motors, unknown to the controller)
---------------------------------------------------------
``τ_applied = clip(τ_cmd, −τ_max, τ_max)`` (``torque_limit``: the URDF ``effort`` or a list),
and the plant integrates ``M q̈ + C q̇ + g = τ_applied − F_v q̇ − F_c tanh(q̇/ε)`` (viscous and
smoothed Coulomb friction, ``ε = coulomb_smoothing`` rad/s). Joint velocity and position
limits (URDF ``velocity``, ``lower``/``upper`` or lists) are **reported** when active (recorded
flags and the fraction of samples in the summary), not enforced.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from vservo.errors import StopSimulation
from vservo.model.camera import Camera, CameraError

__all__ = [
    "AREA_RATES",
    "FRAME_RATE_RANGE",
    "ON_TARGET_LOST",
    "PROJECTIONS",
    "ActuationOptions",
    "Actuator",
    "SensingError",
    "SensingOptions",
    "blob_features",
    "exact_sphere_features",
    "render_sphere",
]

FRAME_RATE_RANGE = (1.0, 1e5)
"""``frame_rate`` bounds [Hz]: 1 Hz to a 100 kHz high-speed camera (each frame is an event
of the sampled-data clock: 10⁹ Hz would be 3·10¹⁰ events in 30 s)."""

PROJECTIONS = ("law7", "exact")
AREA_RATES = ("measured", "filtered")
ON_TARGET_LOST = ("stop", "hold")


class SensingError(ValueError):
    """An invalid sensing/actuation option; ``key`` names it (e.g. ``"frame_rate"``)."""

    def __init__(self, message: str, key: str) -> None:
        super().__init__(message)
        self.key = key


def _positive(name: str, value: float | None, allow_zero: bool = False) -> None:
    if value is None:
        return
    ok = math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise SensingError(f"must be a finite number {bound}, got {value!r}", name)


@dataclass(frozen=True)
class SensingOptions:
    """Camera timing and measurement options (module docstring); all off by default.

    Parameters
    ----------
    frame_rate : float, optional
        Camera frame rate [Hz] in :data:`FRAME_RATE_RANGE`; features are sampled at
        ``j / frame_rate`` and held. Default: one frame per controller sample.
    latency_frames : int
        Delay of each frame, in frames (needs ``frame_rate``).
    latency : float
        Fixed delay [s] (exclusive with ``latency_frames``).
    pixel_noise, area_noise : float
        Centroid noise std [px]; relative area noise std [-].
    quantize : float
        Grid [px] of the reported centroid (area on ``quantize²``); 0 = off.
    outlier_probability, outlier_scale : float
        Per-frame outlier probability and the outlier std [px].
    area_rate : {"measured", "filtered"}
    area_rate_filter : float
        Time constant ``T_f`` [s] of the filtered derivative.
    projection : {"law7", "exact"}
    image_pipeline : bool
        Render, threshold and take image moments (needs ``camera.image_bounds``).
    supersample : int
        Samples per pixel side of the renderer (1 = binary at pixel centres).
    seed : int
        Seed of the run's random generator.
    on_target_lost : {"stop", "hold"}
        Stop the run when the target leaves the image / goes behind the camera, or keep the
        last measurement (the true-feature signals are NaN while it is not visible).
    """

    frame_rate: float | None = None
    latency_frames: int = 0
    latency: float = 0.0
    pixel_noise: float = 0.0
    area_noise: float = 0.0
    quantize: float = 0.0
    outlier_probability: float = 0.0
    outlier_scale: float = 0.0
    area_rate: str = "measured"
    area_rate_filter: float = 0.02
    projection: str = "law7"
    image_pipeline: bool = False
    supersample: int = 1
    seed: int = 0
    on_target_lost: str = "stop"

    def __post_init__(self) -> None:
        _positive("frame_rate", self.frame_rate)
        low, high = FRAME_RATE_RANGE
        if self.frame_rate is not None and not low <= self.frame_rate <= high:
            raise SensingError(
                f"must be in [{low:g}, {high:g}] Hz, got {self.frame_rate:g}", "frame_rate"
            )
        if isinstance(self.latency_frames, bool) or not isinstance(self.latency_frames, int):
            raise SensingError(
                f"must be a whole number of frames, got {self.latency_frames!r}", "latency_frames"
            )
        if self.latency_frames < 0:
            raise SensingError(f"must be >= 0, got {self.latency_frames}", "latency_frames")
        if self.latency_frames and self.frame_rate is None:
            raise SensingError("needs sensing.frame_rate (a delay in frames)", "latency_frames")
        if self.latency_frames and self.latency:
            raise SensingError("give latency_frames or latency [s], not both", "latency")
        for name in ("latency", "pixel_noise", "area_noise", "quantize", "outlier_scale"):
            _positive(name, getattr(self, name), allow_zero=True)
        p = self.outlier_probability
        if not (math.isfinite(p) and 0.0 <= p <= 1.0):
            raise SensingError(f"must be in [0, 1], got {p!r}", "outlier_probability")
        _positive("area_rate_filter", self.area_rate_filter)
        for name, choices in (
            ("area_rate", AREA_RATES),
            ("projection", PROJECTIONS),
            ("on_target_lost", ON_TARGET_LOST),
        ):
            if getattr(self, name) not in choices:
                raise SensingError(
                    f"{getattr(self, name)!r} is not one of: {', '.join(choices)}", name
                )
        if not isinstance(self.supersample, int) or not 1 <= self.supersample <= 16:
            raise SensingError(
                f"must be an integer in 1..16, got {self.supersample!r}", "supersample"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SensingError(f"must be an integer >= 0, got {self.seed!r}", "seed")

    @property
    def delay(self) -> float:
        """Measurement delay [s]."""
        if self.latency_frames:
            return self.latency_frames / self.frame_rate
        return float(self.latency)

    @property
    def noisy(self) -> bool:
        return bool(self.pixel_noise or self.area_noise or self.outlier_probability)

    @property
    def sampled(self) -> bool:
        """Whether these options need the sampled-data runner (frames, not a smooth rhs)."""
        return bool(
            self.frame_rate is not None
            or self.delay
            or self.noisy
            or self.quantize
            or self.image_pipeline
            or self.area_rate != "measured"
            or self.on_target_lost != "stop"
        )

    @property
    def active(self) -> bool:
        return self.sampled or self.projection != "law7"

    def describe(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _limit_vector(name: str, value, n: int) -> np.ndarray | str | None:
    if value is None or (isinstance(value, str) and value == "urdf"):
        return value
    arr = np.asarray(value, dtype=float).reshape(-1) if not isinstance(value, str) else None
    if arr is None:
        raise SensingError(f"expected 'urdf', a number or {n} numbers, got {value!r}", name)
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.size != n:
        raise SensingError(f"expected {n} numbers (one per joint), got {arr.size}", name)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise SensingError(f"must be finite and > 0, got {arr.tolist()}", name)
    return arr


@dataclass(frozen=True)
class ActuationOptions:
    """Motor limits and plant friction (module docstring); all off by default.

    ``torque_limit``, ``velocity_limit``: None, ``"urdf"``, a number or one per joint;
    ``position_limit``: None, ``"urdf"`` or ``[[lower, upper], ...]``; ``viscous``
    [N·m·s/rad] and ``coulomb`` [N·m]: a number or one per joint (≥ 0).
    """

    torque_limit: Any = None
    velocity_limit: Any = None
    position_limit: Any = None
    viscous: Any = 0.0
    coulomb: Any = 0.0
    coulomb_smoothing: float = 0.01

    @property
    def active(self) -> bool:
        return bool(
            self.torque_limit is not None
            or self.velocity_limit is not None
            or self.position_limit is not None
            or np.any(np.asarray(self.viscous, float) != 0)
            or np.any(np.asarray(self.coulomb, float) != 0)
        )

    def resolve(self, model) -> dict[str, np.ndarray | None]:
        """Per-joint arrays against a Pinocchio model (None = off). Raises SensingError."""
        n = model.nv
        out: dict[str, np.ndarray | None] = {}
        for name, urdf in (
            ("torque_limit", model.effortLimit),
            ("velocity_limit", model.velocityLimit),
        ):
            value = _limit_vector(name, getattr(self, name), n)
            if isinstance(value, str):
                lim = np.asarray(urdf, float).copy()
                good = np.isfinite(lim) & (lim > 0)
                if not np.any(good):
                    raise SensingError("'urdf': the URDF gives no limits for any joint", name)
                lim[~good] = np.inf
                value = lim
            out[name] = value
        pos = self.position_limit
        if pos is None:
            out["position_lower"] = out["position_upper"] = None
        else:
            if isinstance(pos, str) and pos == "urdf":
                lo = np.asarray(model.lowerPositionLimit, float).copy()
                hi = np.asarray(model.upperPositionLimit, float).copy()
            else:
                try:
                    arr = np.asarray(pos, dtype=float)
                except (TypeError, ValueError):
                    arr = np.zeros(0)
                if arr.shape != (n, 2):
                    raise SensingError(
                        f"expected 'urdf' or {n} pairs [lower, upper], got {pos!r}",
                        "position_limit",
                    )
                lo, hi = arr[:, 0].copy(), arr[:, 1].copy()
                if np.any(np.isnan(arr)) or np.any(lo >= hi):
                    raise SensingError(
                        f"each pair needs lower < upper, got {arr.tolist()}", "position_limit"
                    )
            out["position_lower"], out["position_upper"] = lo, hi
        for name in ("viscous", "coulomb"):
            try:
                arr = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise SensingError(f"expected a number or {n} numbers", name) from None
            if arr.size == 1:
                arr = np.full(n, float(arr[0]))
            if arr.size != n:
                raise SensingError(f"expected {n} numbers (one per joint), got {arr.size}", name)
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise SensingError(f"must be finite and >= 0, got {arr.tolist()}", name)
            out[name] = arr if np.any(arr) else None
        _positive("coulomb_smoothing", self.coulomb_smoothing)
        return out

    def describe(self) -> dict[str, Any]:
        return {
            k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
            for k, v in ((k, getattr(self, k)) for k in self.__dataclass_fields__)
        }


# ---------------------------------------------------------------------- projection
def exact_sphere_features(
    camera: Camera, p_b: np.ndarray, p_b_dot: np.ndarray, radius: float
) -> tuple[np.ndarray, float]:
    """Exact image ellipse of a sphere: ``([x_c, y_c, area], ȧ)`` (module docstring).

    Raises :class:`~vservo.model.camera.CameraError` when the sphere is not entirely in front of
    the camera (``Z² ≤ r²`` or ``Z ≤ 0``: its image is not an ellipse).
    """
    R = camera.rotation
    C = R @ (np.asarray(p_b, float) - camera.position)
    Cd = R @ np.asarray(p_b_dot, float)
    X, Y, Z = C.tolist()
    r2 = radius * radius
    w = Z * Z - r2
    if not (Z > 0.0 and w > 0.0):
        raise CameraError(
            f"target behind the camera (z_c = {Z:.4g} m, sphere radius {radius:.3g} m): the "
            "sphere's image is not an ellipse"
        )
    s = X * X + Y * Y + Z * Z - r2
    fx, fy = camera.focal.tolist()
    ox, oy = camera.principal_point.tolist()
    K = math.pi * r2 * fx * fy
    area = K * math.sqrt(s) * w**-1.5
    s_dot = 2.0 * float(C @ Cd)
    w_dot = 2.0 * Z * float(Cd[2])
    a_dot = area * (0.5 * s_dot / s - 1.5 * w_dot / w)
    g = Z / w
    return np.array((fx * X * g + ox, fy * Y * g + oy, area)), a_dot


MAX_RENDER_SAMPLES = 20_000_000
"""Largest rasterization of one frame (samples; ≈ 40 B each in temporaries)."""


def render_sphere(
    camera: Camera, p_b: np.ndarray, radius: float, supersample: int = 1
) -> tuple[np.ndarray, float, float] | None:
    """Rasterize the sphere's image in its bounding box: ``(coverage, x0, y0)`` or None.

    ``coverage[j, i]`` ∈ [0, 1] is the fraction of the pixel whose centre is
    ``(x0 + i, y0 + j)`` covered by the sphere's image (``supersample``² samples). Pixels are
    those of ``camera.image_bounds`` (centres at ``x_min + i + ½``); None when no pixel of the
    image sees the sphere (or it is not entirely in front of the camera).
    """
    if camera.image_bounds is None:
        raise CameraError("the image pipeline needs camera.image_bounds", key="image_bounds")
    C = camera.rotation @ (np.asarray(p_b, float) - camera.position)
    X, Y, Z = C.tolist()
    r2 = radius * radius
    w = Z * Z - r2
    if not (Z > 0.0 and w > 0.0):
        return None
    d2 = X * X + Y * Y + Z * Z
    fx, fy = camera.focal.tolist()
    ox, oy = camera.principal_point.tolist()
    g = Z / w
    cx, cy = fx * X * g + ox, fy * Y * g + oy
    half = max(fx, fy) * radius * math.sqrt(d2 - r2) / w + 2.0  # semi-major + margin [px]
    (x_min, x_max), (y_min, y_max) = camera.image_bounds.tolist()
    i0 = max(0, math.floor(cx - half - x_min - 0.5))
    i1 = min(math.ceil(x_max - x_min), math.ceil(cx + half - x_min + 0.5))
    j0 = max(0, math.floor(cy - half - y_min - 0.5))
    j1 = min(math.ceil(y_max - y_min), math.ceil(cy + half - y_min + 0.5))
    if i1 <= i0 or j1 <= j0:
        return None
    s = supersample
    samples = (i1 - i0) * (j1 - j0) * s * s
    if samples > MAX_RENDER_SAMPLES:
        raise StopSimulation(
            f"the target's image would need {samples:,} samples to render (more than "
            f"{MAX_RENDER_SAMPLES:,}: ≈ {samples * 40 / 2**30:.1f} GiB); lower "
            "image_pipeline.supersample or the image_bounds"
        )
    offsets = (np.arange(s) + 0.5) / s  # sample positions inside a pixel
    xs = x_min + (np.arange(i0, i1)[:, None] + offsets[None, :]).ravel()
    ys = y_min + (np.arange(j0, j1)[:, None] + offsets[None, :]).ravel()
    mx = ((xs - ox) / fx)[None, :]
    my = ((ys - oy) / fy)[:, None]
    dot = mx * X + my * Y + Z  # m · C with m = (mx, my, 1)
    inside = (dot > 0.0) & (dot * dot >= (mx * mx + my * my + 1.0) * (d2 - r2))
    cov = inside.reshape(j1 - j0, s, i1 - i0, s).mean(axis=(1, 3))
    if not cov.any():
        return None
    return cov, x_min + i0 + 0.5, y_min + j0 + 0.5


def blob_features(coverage: np.ndarray, x0: float, y0: float) -> np.ndarray | None:
    """Centroid and area ``[x, y, m00]`` of the thresholded blob (coverage ≥ ½), or None."""
    mask = coverage >= 0.5
    m00 = int(mask.sum())
    if m00 == 0:
        return None
    jj, ii = np.nonzero(mask)
    return np.array((x0 + ii.mean(), y0 + jj.mean(), float(m00)))


# ---------------------------------------------------------------------- actuator
class Actuator:
    """The plant's motors (module docstring): what torque the plant receives for a command,
    the friction it feels, and which limits are active.

    Parameters
    ----------
    options : ActuationOptions
    model : pinocchio.Model
        The plant's model (its URDF limits for ``"urdf"``).
    """

    def __init__(self, options: ActuationOptions, model) -> None:
        lim = options.resolve(model)
        self.options = options
        self.tau_max = lim["torque_limit"]
        self.v_max = lim["velocity_limit"]
        self.q_lo, self.q_hi = lim["position_lower"], lim["position_upper"]
        self.viscous, self.coulomb = lim["viscous"], lim["coulomb"]
        self.eps = float(options.coulomb_smoothing)
        self.limited = self.tau_max is not None or self.v_max is not None or self.q_lo is not None
        """Whether a limit is set (then the runner records ``tau_cmd`` and the flags)."""

    def apply(self, tau: np.ndarray) -> np.ndarray:
        """``τ_applied = clip(τ_cmd, −τ_max, τ_max)`` [N·m] (the command itself without a
        limit)."""
        if self.tau_max is None:
            return tau
        return np.clip(tau, -self.tau_max, self.tau_max)

    def plant_torque(self, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The net joint torque ``τ − F_v θ̇ − F_c tanh(θ̇/ε)`` [N·m] the plant's ABA
        integrates (``tau`` itself, not a copy, without friction)."""
        if self.viscous is None and self.coulomb is None:
            return tau
        tau = tau.copy()
        if self.viscous is not None:
            tau -= self.viscous * v
        if self.coulomb is not None:
            tau -= self.coulomb * np.tanh(v / self.eps)
        return tau

    def flags(self, q: np.ndarray, v: np.ndarray, tau_cmd: np.ndarray) -> dict[str, np.ndarray]:
        """Per-joint 0/1 flags of the active limits: ``tau_saturated``,
        ``velocity_limit_active``, ``position_limit_active``."""
        out = {}
        if self.tau_max is not None:
            out["tau_saturated"] = (np.abs(tau_cmd) > self.tau_max).astype(float)
        if self.v_max is not None:
            out["velocity_limit_active"] = (np.abs(v) > self.v_max).astype(float)
        if self.q_lo is not None:
            out["position_limit_active"] = ((q < self.q_lo) | (q > self.q_hi)).astype(float)
        return out
