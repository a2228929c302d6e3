"""The adaptation stage: the generic head fitted to one frontal photo (paper §4).

:func:`adapt_head` runs the paper's four steps on a :class:`~mpeg4face.assets.head.HeadModel`:

i.   **calibration** (:func:`~mpeg4face.adapt.camera.calibrate_camera`): focal length from the
     two calibration ear points, principal point from the nose tip, scale from the outer eye
     corners;
ii.  **feature points**: each control vertex's marked pixel is back-projected to 3-D at the
     generic model's depth z (the paper keeps z);
iii. **interpolation** (:class:`~mpeg4face.adapt.rbf.RBFWarp`): one compact-support RBF system
     per adaptation, solved for the x and y displacements of the controls, evaluated at every
     vertex; z stays as in the generic model. The result is exact at the controls.
iv.  **texture** (:func:`~mpeg4face.adapt.texture.build_texture`): the photo as texture, UV =
     projection, a fill for what faces away.

Rigid parts (eyeballs, teeth, mouth cavity: ``HeadPart.rigid``) are never warped: each part is
translated by the warp's displacement at its anchor (the pivot named like the part, e.g.
``eye_l``, else the part's vertex centroid), so pairwise distances inside a part are preserved
exactly. All pivots (``7.1``, ``eye_l``, ``eye_r``, ``jaw_l``, ``jaw_r`` ...) are warped like
vertices (x, y from the RBF, z unchanged), so the animation table rotates about the adapted
pivots.

The support radius is a fraction of the largest distance between two vertices of the head
(paper §5: 0.1 to 0.25). That distance is computed from the convex hull once per vertex array
and cached. ``bench/bench_adapt.py`` measures the held-out NME of every function and radius on
the five frontal photos (table (b)): all lie within 0.55 % of each other and none folds a
camera-facing triangle. For the default function phi(2,1) (the paper's suggestion, C2 and
positive definite in 3-D) the radius 0.10 scores best: 3.81 % at 0.10, 3.87 % at 0.15, 3.96 %
at 0.20, 4.02 % at 0.25; hence :data:`DEFAULT_RADIUS` = 0.10 (29 mm on the generic head).
Counted over the three near-frontal AFLW photos as well, 0.15 is better (4.04 % against
4.20 % over all eight); the default follows the frontal photos the method is made for.
"""

from __future__ import annotations

import time
import warnings
import weakref
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from mpeg4face.assets.head import HeadModel
from mpeg4face.fap.errors import InputError

from .camera import CAMERA_DISTANCE_MM, Camera, calibrate_camera
from .estimate import estimate_missing
from .points import FeaturePoints, fp_sort_key
from .pose import Pose, check_pose, estimate_pose
from .rbf import DEFAULT_RBF, RBFWarp, largest_distance, rbf_function
from .texture import Texture, build_texture
from .validate import validate_points

#: Default support radius, as a fraction of the head's largest vertex distance.
DEFAULT_RADIUS = 0.10
#: Default pose limits (beyond them the photo is rejected; the paper's +-10/+-5 deg warn).
#: The pitch limit is wider than :func:`~mpeg4face.adapt.pose.check_pose`'s 15 deg because the
#: affine pose against the generic head reads 13 to 19 deg of pitch on the four LFPW portraits
#: of the bench, which adapt well (the generic head's depth profile biases pitch).
DEFAULT_MAX_YAW_DEG = 20.0
DEFAULT_MAX_PITCH_DEG = 25.0
#: The points the calibration needs besides the ears.
NOSE_TIP = "9.3"
OUTER_EYE_CORNERS = ("3.7", "3.12")
#: Above this vertex count the warp evaluates the support with a cached k-d tree.
TREE_MIN_VERTICES = 20_000

_CACHE: dict[int, dict] = {}


def _geometry_cache(vertices: np.ndarray) -> dict:
    """Per vertex array: its largest vertex distance and (for big meshes) a k-d tree."""
    key = id(vertices)
    entry = _CACHE.get(key)
    if entry is None or entry["ref"]() is not vertices:
        entry = {"ref": weakref.ref(vertices), "diameter": largest_distance(vertices)}
        _CACHE[key] = entry
        weakref.finalize(vertices, _CACHE.pop, key, None)
    return entry


def head_diameter(head: HeadModel) -> float:
    """Largest distance between two vertices of ``head`` (mm), cached per vertex array."""
    return _geometry_cache(head.vertices)["diameter"]


def _deformable(head: HeadModel) -> np.ndarray:
    """(k,) int64 indices of the vertices the RBF warps (all parts that are not rigid)."""
    entry = _geometry_cache(head.vertices)
    key = ("deformable", tuple((p.vertex_start, p.vertex_stop) for p in head.parts if p.rigid))
    if key not in entry:
        mask = np.ones(len(head.vertices), bool)
        for p in head.parts:
            if p.rigid:
                mask[p.vertex_slice] = False
        entry[key] = np.flatnonzero(mask)
    return entry[key]


def _deformable_tree(head: HeadModel, idx: np.ndarray) -> cKDTree:
    """A k-d tree of ``head.vertices[idx]``, cached with the vertex array."""
    entry = _geometry_cache(head.vertices)
    key = ("tree", len(idx), int(idx[0]) if len(idx) else -1, int(idx[-1]) if len(idx) else -1)
    if key not in entry:
        entry[key] = cKDTree(head.vertices[idx])
    return entry[key]


@dataclass(frozen=True, eq=False)
class Adaptation:
    """The result of :func:`adapt_head`.

    Attributes
    ----------
    head : the adapted head (same vertex count, faces, parts and feature point indices as the
        generic head; moved vertices and pivots; the photo texture and UVs when textured).
    camera : the calibrated camera.
    controls : the control feature points used, in order.
    estimated : the controls (and calibration points) that were estimated, not marked.
    points : the feature points after estimation (marked + estimated).
    rbf_function : the RBF's name, or None for calibration only.
    radius_fraction, radius_mm : the support radius (fraction of ``diameter_mm``, and mm).
    diameter_mm : largest distance between two vertices of the generic head.
    warp : the solved interpolant (None for calibration only).
    pose : the estimated head pose of the photo (None when not estimated).
    texture : the texture and UVs (None when not textured).
    feature_points_projected : every feature point of the adapted head -> (2,) photo pixels.
    residuals_px : control id -> distance between its projection and its mark (pixels).
    timings_ms : stage -> milliseconds.
    """

    head: HeadModel
    camera: Camera
    controls: tuple[str, ...]
    estimated: frozenset[str]
    points: FeaturePoints
    rbf_function: str | None
    radius_fraction: float
    radius_mm: float
    diameter_mm: float
    warp: RBFWarp | None
    pose: Pose | None
    texture: Texture | None
    feature_points_projected: dict[str, np.ndarray]
    residuals_px: dict[str, float]
    timings_ms: dict[str, float] = field(default_factory=dict)

    def report(self) -> dict:
        """The content of ``adaptation.json`` (JSON-ready)."""
        pose = None
        if self.pose is not None:
            pose = {
                "yaw_deg": round(self.pose.yaw_deg, 3),
                "pitch_deg": round(self.pose.pitch_deg, 3),
                "roll_deg": round(self.pose.roll_deg, 3),
                "method": self.pose.method,
                "residual_px": round(float(self.pose.residual_px), 3),
                "n_points": self.pose.n_points,
            }
        fapu = self.head.fapu()
        return {
            "controls": list(self.controls),
            "estimated": sorted(self.estimated, key=fp_sort_key),
            "camera": self.camera.to_dict(),
            "fapu": {k: round(v, 6) for k, v in fapu.as_dict().items()},
            "rbf": {
                "function": self.rbf_function,
                "radius_fraction": self.radius_fraction,
                "radius_mm": round(self.radius_mm, 6),
                "head_diameter_mm": round(self.diameter_mm, 6),
            },
            "feature_points_projected": {
                fp: [round(float(x), 4) for x in self.feature_points_projected[fp]]
                for fp in sorted(self.feature_points_projected, key=fp_sort_key)
            },
            "residuals_px": {k: float(f"{v:.3g}") for k, v in self.residuals_px.items()},
            "pose": pose,
            "texture": None if self.texture is None else {
                "size": [int(self.texture.image.shape[1]), int(self.texture.image.shape[0])],
                "margin_px": self.texture.margin_px,
                "skin_rgb": list(self.texture.skin_rgb),
                "hair_rgb": list(self.texture.hair_rgb),
                "photo_vertices": int((self.texture.photo_weight >= 1.0).sum()),
                "fill_vertices": int((self.texture.photo_weight <= 0.0).sum()),
            },
            "vertex_count": int(len(self.head.vertices)),
            "face_count": int(len(self.head.faces)),
            "timings_ms": {k: round(v, 3) for k, v in self.timings_ms.items()},
        }


def _check_controls(head: HeadModel, controls: Iterable[str]) -> tuple[str, ...]:
    out: list[str] = []
    for c in controls:
        c = str(c).strip()
        if not c:
            continue
        if c not in head.feature_points:
            raise InputError(
                f"control point {c!r} is not a feature point of the head {head.name!r}; "
                f"known: {', '.join(sorted(head.feature_points, key=fp_sort_key))}"
            )
        if c not in out:
            out.append(c)
    if len(out) < 4:
        raise InputError(
            f"{len(out)} control points given; the RBF step needs at least 4 (the default is "
            f"{len(head.control_points)}: {', '.join(head.control_points)})"
        )
    return tuple(out)


def adapt_head(
    head: HeadModel,
    photo: np.ndarray,
    points: FeaturePoints,
    *,
    rbf: str | None = DEFAULT_RBF,
    radius: float = DEFAULT_RADIUS,
    controls: Sequence[str] | None = None,
    max_yaw: float = DEFAULT_MAX_YAW_DEG,
    max_pitch: float = DEFAULT_MAX_PITCH_DEG,
    camera_distance_mm: float = CAMERA_DISTANCE_MM,
    texture: bool = True,
    pose: bool = True,
) -> Adaptation:
    """Adapt ``head`` to the face in ``photo`` marked by ``points`` (paper §4).

    Parameters
    ----------
    head : the generic head (not changed).
    photo : (h, w, 3) uint8 RGB photo.
    points : feature points marked on the photo (pixels, x right, y down). Controls and
        calibration points that are missing are estimated
        (:func:`~mpeg4face.adapt.estimate.estimate_missing`) and reported in ``estimated``.
    rbf : the RBF name (``"phi_0_0"`` ... ``"phi_3_3"``), or None for calibration only (the
        generic head projected by the calibrated camera, no interpolation).
    radius : support radius as a fraction of the head's largest vertex distance.
    controls : control feature point ids (default ``head.control_points``).
    max_yaw, max_pitch : reject photos whose estimated pose exceeds these (degrees).
    camera_distance_mm : the fixed camera distance D.
    texture : build the photo texture and UVs.
    pose : estimate and check the head pose.
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    photo = np.asarray(photo)
    if photo.ndim != 3 or photo.shape[2] < 3 or photo.dtype != np.uint8:
        raise InputError(f"the photo must be (h, w, 3) uint8 RGB, got {photo.shape} {photo.dtype}")
    if rbf is not None:
        rbf = rbf_function(rbf).name
        if not 0.0 < radius <= 2.0:
            raise InputError(
                f"--radius {radius:g} is outside (0, 2]; it is a fraction of the head's largest "
                "vertex distance (the paper uses 0.1 to 0.25)"
            )
    ctrl = _check_controls(head, head.control_points if controls is None else controls)
    ears = tuple(head.calibration_ear_points)
    if len(ears) != 2:
        raise InputError(f"head {head.name!r} names {len(ears)} calibration ear points, not 2")
    needed = list(dict.fromkeys((*ctrl, *ears, NOSE_TIP, *OUTER_EYE_CORNERS)))
    head_fp = head.fp_positions()
    marked = points
    if any(fp not in points for fp in needed):
        points = estimate_missing(points, needed=needed, head_positions=head_fp)
    estimated = frozenset(fp for fp in needed if fp in points.estimated)
    h, w = photo.shape[:2]
    # only the points the adaptation uses are checked (validate_points compares all pairs)
    used = FeaturePoints({fp: points[fp] for fp in needed},
                         estimated=points.estimated & set(needed), source=points.source,
                         image_size=(w, h))
    validate_points(used, image_size=(w, h), required=(*ears, NOSE_TIP, *OUTER_EYE_CORNERS))
    timings["estimate"] = _lap(t0)

    est_pose = None
    if pose:
        t = time.perf_counter()
        est_pose = estimate_pose(marked, head_positions=head_fp, method="affine")
        check_pose(est_pose, max_yaw=max_yaw, max_pitch=max_pitch, source=marked.source or None)
        timings["pose"] = _lap(t)

    t = time.perf_counter()
    verts = head.vertices
    fpi = head.feature_points
    camera = calibrate_camera(
        ears3d=verts[[fpi[e] for e in ears]],
        ears_px=points.array(list(ears)),
        nose3d=verts[fpi[NOSE_TIP]],
        nose_px=points[NOSE_TIP],
        eyes3d=verts[[fpi[e] for e in OUTER_EYE_CORNERS]],
        eyes_px=points.array(list(OUTER_EYE_CORNERS)),
        image_size=(w, h),
        distance_mm=camera_distance_mm,
    )
    timings["calibrate"] = _lap(t)

    diameter = head_diameter(head)
    radius_mm = radius * diameter
    new_vertices = verts
    pivots = dict(head.pivots)
    warp = None
    if rbf is not None:
        t = time.perf_counter()
        idx = np.array([fpi[c] for c in ctrl])
        uniq, inverse = np.unique(idx, return_inverse=True)
        src = verts[uniq]
        marks = points.array(list(ctrl))
        # controls on one vertex (e.g. 2.2 and 2.3 with closed lips): their mean mark
        mark_u = np.zeros((len(uniq), 2))
        np.add.at(mark_u, inverse, marks)
        mark_u /= np.bincount(inverse, minlength=len(uniq))[:, None]
        target = camera.back_project(mark_u, src[:, 2])
        warp = RBFWarp.from_estimate(
            src, target[:, :2] - src[:, :2], function=rbf, radius=radius_mm
        )
        timings["solve"] = _lap(t)
        t = time.perf_counter()
        new_vertices = _apply_warp(head, warp)
        if pivots:
            names = list(pivots)
            pv = np.array([pivots[k] for k in names])
            moved = pv.copy()
            moved[:, :2] += warp.warp(pv, method="dense")
            pivots = {k: moved[i] for i, k in enumerate(names)}
        timings["warp"] = _lap(t)

    t = time.perf_counter()
    adapted = head.with_vertices(new_vertices, pivots=pivots, name=f"{head.name}-adapted")
    positions = adapted.fp_positions()
    fp_ids = list(positions)
    proj = camera.project(np.array([positions[k] for k in fp_ids]))
    projected = {k: proj[i] for i, k in enumerate(fp_ids)}
    residuals = {c: float(np.linalg.norm(projected[c] - points[c])) for c in ctrl}
    timings["project"] = _lap(t)

    tex = None
    if texture:
        t = time.perf_counter()
        tex = _texture(adapted, camera, photo, projected)
        adapted = adapted.with_vertices(adapted.vertices, uv=tex.uv, texture=tex.image)
        timings["texture"] = _lap(t)
    timings["total"] = _lap(t0)
    return Adaptation(
        head=adapted,
        camera=camera,
        controls=ctrl,
        estimated=estimated,
        points=points,
        rbf_function=rbf,
        radius_fraction=float(radius),
        radius_mm=float(radius_mm),
        diameter_mm=float(diameter),
        warp=warp,
        pose=est_pose,
        texture=tex,
        feature_points_projected=projected,
        residuals_px=residuals,
        timings_ms=timings,
    )


def _lap(t: float) -> float:
    return (time.perf_counter() - t) * 1000.0


def _apply_warp(head: HeadModel, warp: RBFWarp, *, method: str = "auto") -> np.ndarray:
    """New (n, 3) vertices: deformable parts warped in x, y; rigid parts translated.

    ``method``: ``"auto"`` uses the cached k-d tree from :data:`TREE_MIN_VERTICES` vertices on,
    else the dense evaluation; ``"dense"`` / ``"tree"`` force one (they agree to rounding).
    """
    verts = head.vertices
    out = np.array(verts, dtype=np.float64, copy=True)
    idx = _deformable(head)
    if method == "auto":
        method = "tree" if len(verts) >= TREE_MIN_VERTICES else "dense"
    pts = verts[idx]
    if method == "tree":
        disp = warp.warp(pts, method="tree", tree=_deformable_tree(head, idx))
    else:
        disp = warp.warp(pts, method="dense")
    out[idx, :2] += disp
    rigid = [p for p in head.parts if p.rigid]
    if rigid:
        anchors = np.array([_anchor(head, p) for p in rigid])
        shift = warp.warp(anchors, method="dense")
        for p, d in zip(rigid, shift, strict=True):
            out[p.vertex_slice, :2] += d
    out.setflags(write=False)  # the adapted head takes it without a copy
    return out


def _anchor(head: HeadModel, part) -> np.ndarray:  # noqa: ANN001
    if part.name in head.pivots:
        return head.pivots[part.name]
    return head.vertices[part.vertex_slice].mean(axis=0)


def _texture(head: HeadModel, camera: Camera, photo: np.ndarray, projected: dict) -> Texture:
    n = len(head.vertices)
    teeth = np.zeros(n, bool)
    cavity = np.zeros(n, bool)
    filled = np.ones(len(head.faces), bool)
    for p in head.parts:
        if p.name.startswith("teeth"):
            teeth[p.vertex_slice] = True
            filled[p.face_slice] = False
        elif p.name.startswith(("mouth", "tongue")):
            cavity[p.vertex_slice] = True
            filled[p.face_slice] = False
    fpi = head.feature_points
    front = head.vertices[fpi[NOSE_TIP]] if NOSE_TIP in fpi else None
    axis = None
    skin = [p for p in head.parts if not p.rigid]
    if front is not None and skin:
        sv = np.concatenate([head.vertices[p.vertex_slice] for p in skin])
        neck = sv[sv[:, 1] <= np.quantile(sv[:, 1], 0.05)].mean(axis=0)
        axis = (front, neck)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return build_texture(
            head.vertices, head.faces, camera, photo, projected,
            filled_faces=filled, teeth_vertices=teeth, cavity_vertices=cavity,
            axis_points=axis,
        )
