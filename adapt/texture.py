"""The photo as the head's texture (paper §4.iv), with a fill for what the photo cannot see.

Each vertex's UV is its projection onto the photo by the calibrated camera, normalised the way
OBJ and glTF-with-flipped-v expect: ``u = (x' + margin + 0.5) / W``, ``v = 1 - (y' + margin +
0.5) / H`` for a texture of W x H pixels that is the photo with ``margin`` pixels added on every
side (x', y' are photo pixels, (0, 0) the centre of the top-left pixel).

The fill rule (what the back of the head, the backs of the ears and anything beyond the
silhouette shows):

1. **Facing.** ``facing = n . view`` with ``n`` the adapted mesh's area-weighted vertex normal
   and ``view`` the unit vector from the vertex to the camera. A vertex with facing >=
   :data:`FACING_PHOTO` takes the photo; facing <= :data:`FACING_FILL` takes the fill; between,
   its UV blends (smoothstep) from the photo position to the fill position, so no triangle has a
   hard seam.
2. **Fill position.** Vertices that take the fill go to a ring around the face in the texture's
   fill area, at radius :data:`RING_FACTOR` x the largest radius of the photo-textured region,
   in a direction that is continuous over the whole back of the head: near the silhouette, the
   vertex's own image direction from the face centre (so blend chords run radially outward,
   never across the face); deeper behind, its angle about the axis from the nose tip to the neck
   (that axis leaves the surface only at the face and at the open neck, so the angle has no
   singular point on the back of the head, where a plain image direction would have one at the
   back of the skull). A closed surface needs one such point (a continuous per-vertex UV map of
   the back cannot avoid it); an open neck has none, and a closed one has it at the bottom of
   the neck, which no view within the paper's limits shows. Going down from the nose tip's
   height to the neck's bottom, the fill position moves outward from the ring into a band
   :data:`NECK_BAND` x the ring radius wide.
3. **Fill colour.** The texture is the photo blended over the fill with the photo weight as
   alpha: each camera-facing triangle is painted (in the photo's pixels) with the mean photo
   weight of its vertices and the result smoothed over :data:`FEATHER_FRACTION` of the photo
   region's radius (at least :data:`FEATHER_PX`), so the photo fades out exactly where the
   mesh's UVs blend towards the fill. The fill is, on the ring, painted by row (hair colour
   above the eye line, skin colour below the mouth line, a linear blend between) and, in the
   outer band, skin. The skin colour is the median of the cheek and forehead patches of the
   photo, the hair colour the median of a patch above the hairline (11.1), both sampled at the
   adapted head's projected feature points. Hence the back of the head shows hair, the neck
   (also at the back) skin, and the backs of the ears a hair-to-skin blend.
4. Parts named ``teeth*`` map to an ivory block and ``mouth*``/``tongue*`` to a dark-red block
   in the texture's top-left corner (outside the ring, never sampled by anything else).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .camera import Camera

#: Facing at and above which a vertex takes the photo only.
FACING_PHOTO = 0.35
#: Facing at and below which a vertex takes the fill only.
FACING_FILL = 0.05
#: Facing below which the ring direction turns fully from image direction to the axis angle.
FACING_AXIS = -0.6
#: Ring radius over the photo-textured region's largest radius from the face centre.
RING_FACTOR = 1.12
#: Radial width of the neck band outside the ring, as a fraction of the ring radius.
NECK_BAND = 0.5
#: The neck band is reached between these values of the height parameter s (0 at the nose tip's
#: height, 1 at the neck's bottom).
NECK_S = (0.35, 0.75)
#: Feather width of the photo region's edge, pixels.
FEATHER_PX = 3
#: Feather width of the photo region's edge as a fraction of the region's radius.
FEATHER_FRACTION = 0.03
#: Texture sides are padded to multiples of this (GL's default row alignment is 4 bytes).
SIDE_MULTIPLE = 4
#: Smallest margin added around the photo, pixels.
MIN_MARGIN_PX = 24

TEETH_RGB = (232, 226, 210)
CAVITY_RGB = (96, 34, 38)
DEFAULT_HAIR_RGB = (60, 45, 35)
_BLOCK = 8


@dataclass(frozen=True, eq=False)
class Texture:
    """A head texture and its per-vertex UVs.

    Attributes
    ----------
    image : (H, W, 3) uint8 RGB, the photo at ``(margin, margin)`` with the fill around it.
    uv : (n, 2) float64 per-vertex texture coordinates in [0, 1] (v up, OBJ/glTF-flipped).
    margin_px : pixels added on each side of the photo.
    photo_weight : (n,) float64, 1 where a vertex takes the photo, 0 where it takes the fill.
    skin_rgb, hair_rgb : the sampled fill colours.
    """

    image: np.ndarray
    uv: np.ndarray
    margin_px: int
    photo_weight: np.ndarray
    skin_rgb: tuple[int, int, int]
    hair_rgb: tuple[int, int, int]

    def pixels_of_uv(self, uv: np.ndarray) -> np.ndarray:
        """(n, 2) photo pixels (x right, y down) of texture coordinates ``uv`` (n, 2)."""
        h, w = self.image.shape[:2]
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return np.column_stack(
            [uv[:, 0] * w - 0.5 - self.margin_px, (1.0 - uv[:, 1]) * h - 0.5 - self.margin_px]
        )


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) unit area-weighted vertex normals (zero for vertices in no face)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.intp)
    a = v[f[:, 0]]
    e1 = v[f[:, 1]] - a
    e2 = v[f[:, 2]] - a
    fn = np.cross(e1, e2)
    n = _incidence(f, len(v)) @ fn
    length = np.sqrt(np.einsum("ij,ij->i", n, n))[:, None]
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


_INCIDENCE: dict[int, tuple] = {}


def _frozen(a: np.ndarray) -> bool:
    """Whether nothing can write to ``a``: it and every array it views are read-only."""
    while not a.flags.writeable:
        if a.base is None:
            return True
        if not isinstance(a.base, np.ndarray):
            return False
        a = a.base
    return False


def _incidence(f: np.ndarray, n: int):  # noqa: ANN202
    """(n, m) sparse vertex-face incidence of the (m, 3) faces ``f``; cached for read-only
    face arrays (a head's), by identity."""
    import weakref

    from scipy.sparse import csr_matrix

    entry = _INCIDENCE.get(id(f))
    if entry is not None and entry[0]() is f and entry[1] == n:
        return entry[2]
    rows = f.T.reshape(-1)
    cols = np.tile(np.arange(len(f)), 3)
    m = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, len(f)))
    if _frozen(f):
        key = id(f)
        _INCIDENCE[key] = (weakref.ref(f), n, m)
        weakref.finalize(f, _INCIDENCE.pop, key, None)
    return m


#: Below this mean projected triangle area (px^2) the region mask splats vertices, not triangles.
SPLAT_AREA_PX2 = 4.0


#: Photo weights are painted in this many levels.
WEIGHT_LEVELS = 8


def _region_weights(tri_px: np.ndarray, tri_w: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(h, w) uint8 image of the (k, 3, 2) pixel triangles painted with their weights (k,)
    in [0, 1] (x 255), in :data:`WEIGHT_LEVELS` levels, higher weights drawn last.

    Triangles are rasterised with ``cv2.fillPoly``; for dense meshes whose triangles are smaller
    than a few pixels that per-polygon cost dominates, so their corners and centroids are
    splatted into the grid instead (the largest weight wins) and the gaps closed (3 x 3).
    """
    import cv2

    h, w = shape
    out = np.zeros((h, w), np.uint8)
    q = np.round(np.clip(tri_w, 0.0, 1.0) * WEIGHT_LEVELS).astype(np.intp)
    value = np.round(255.0 * np.arange(WEIGHT_LEVELS + 1) / WEIGHT_LEVELS).astype(np.uint8)
    a, b, c = tri_px[:, 0], tri_px[:, 1], tri_px[:, 2]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                        - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    if len(tri_px) > 2000 and float(area.mean()) < SPLAT_AREA_PX2:
        pts = np.concatenate([tri_px.reshape(-1, 2), tri_px.mean(axis=1)])
        val = np.concatenate([np.repeat(value[q], 3), value[q]])
        ij = np.round(pts).astype(np.intp)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        np.maximum.at(out, (ij[ok, 1], ij[ok, 0]), val[ok])
        kernel = np.ones((3, 3), np.uint8)
        return cv2.erode(cv2.dilate(out, kernel), kernel)
    shift = 2
    pts = np.round(tri_px * (1 << shift)).astype(np.int32)
    for level in range(1, WEIGHT_LEVELS + 1):
        sel = q == level
        if sel.any():
            cv2.fillPoly(out, pts[sel].reshape(-1, 3, 2), int(value[level]),
                         lineType=cv2.LINE_8, shift=shift)
    return out


def _smoothstep(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _median_patch(photo: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray | None:
    h, w = photo.shape[:2]
    r = max(1, int(round(radius)))
    samples = []
    for cx, cy in np.asarray(centres, dtype=np.float64).reshape(-1, 2):
        x0, x1 = int(round(cx)) - r, int(round(cx)) + r + 1
        y0, y1 = int(round(cy)) - r, int(round(cy)) + r + 1
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 > x0 and y1 > y0:
            samples.append(photo[y0:y1, x0:x1].reshape(-1, 3))
    if not samples:
        return None
    return np.median(np.concatenate(samples), axis=0)


def sample_fill_colours(
    photo: np.ndarray, fp_px: Mapping[str, np.ndarray]
) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """(skin, hair) RGB sampled from the photo at the projected feature points ``fp_px``.

    Skin: median of patches on both cheeks (between the outer eye corner and the lip corner,
    or 5.1/5.2 where present) and on the forehead (between the brows and the hairline).
    Hair: median of a patch above the hairline 11.1, a third of the way to the top of the head
    (11.4). Patch radius: 8 % of the outer eye corner distance.
    """
    p = {k: np.asarray(v, dtype=np.float64) for k, v in fp_px.items()}
    eye = np.linalg.norm(p["3.7"] - p["3.12"]) if "3.7" in p and "3.12" in p else 60.0
    rad = 0.08 * eye
    skin_centres = []
    for cheek, (a, b) in (("5.1", ("3.7", "8.3")), ("5.2", ("3.12", "8.4"))):
        if cheek in p:
            skin_centres.append(p[cheek])
        elif a in p and b in p:
            skin_centres.append(0.5 * (p[a] + p[b]))
    if "11.1" in p and "4.1" in p and "4.2" in p:
        skin_centres.append(0.5 * (p["11.1"] + 0.5 * (p["4.1"] + p["4.2"])))
    skin = _median_patch(photo, np.array(skin_centres), rad) if skin_centres else None
    if skin is None:
        skin = np.median(photo.reshape(-1, 3), axis=0)
    hair = None
    if "11.1" in p:
        top = p.get("11.4", p["11.1"] - np.array([0.0, eye]))
        hair = _median_patch(photo, (p["11.1"] + (top - p["11.1"]) / 3.0)[None], 1.5 * rad)
    if hair is None:
        hair = np.array(DEFAULT_HAIR_RGB, dtype=np.float64)
    to_rgb = lambda c: tuple(int(round(float(x))) for x in c)  # noqa: E731
    return to_rgb(skin), to_rgb(hair)


def build_texture(
    vertices: np.ndarray,
    faces: np.ndarray,
    camera: Camera,
    photo: np.ndarray,
    fp_px: Mapping[str, np.ndarray],
    *,
    filled_faces: np.ndarray | None = None,
    teeth_vertices: np.ndarray | None = None,
    cavity_vertices: np.ndarray | None = None,
    axis_points: Sequence[np.ndarray] | None = None,
) -> Texture:
    """Texture image and per-vertex UVs for the adapted head (rule in the module docstring).

    Parameters
    ----------
    vertices : (n, 3) float64 adapted vertices, mm.
    faces : (m, 3) int faces (all parts; normals are per part because parts share no vertex).
    camera : the calibrated camera of the photo.
    photo : (h, w, 3) uint8 RGB.
    fp_px : feature point id -> (2,) projected pixels of the adapted head (colour sampling).
    filled_faces : (m,) bool, faces that may open the photo region (default all but the
        teeth/cavity faces).
    teeth_vertices, cavity_vertices : (n,) bool masks of vertices mapped to the colour blocks.
    axis_points : (front, neck) model points of the fill axis; default the nose tip (the most
        forward vertex) and the centre of the lowest 5 % of the vertices.
    """
    import cv2

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.intp)
    n = len(v)
    photo = np.ascontiguousarray(photo[..., :3], dtype=np.uint8)
    h, w = photo.shape[:2]
    teeth = np.zeros(n, bool) if teeth_vertices is None else np.asarray(teeth_vertices, bool)
    cavity = np.zeros(n, bool) if cavity_vertices is None else np.asarray(cavity_vertices, bool)
    blocked = teeth | cavity

    proj = camera.project(v)
    normals = vertex_normals(v, f)
    facing = np.einsum("ij,ij->i", normals, camera.view_directions(v))
    weight = _smoothstep(facing, FACING_FILL, FACING_PHOTO)
    weight[blocked] = 0.0

    open_v = ~blocked
    photo_v = (weight >= 1.0) & open_v
    centre = proj[photo_v].mean(axis=0) if photo_v.any() else proj[open_v].mean(axis=0)
    radius = float(np.linalg.norm(proj[photo_v] - centre, axis=1).max()) if photo_v.any() else (
        0.5 * min(w, h)
    )
    ring = RING_FACTOR * radius + 2.0

    # ring direction: image direction near the silhouette, axis angle deeper behind
    d_img = proj - centre
    d_img /= np.maximum(np.linalg.norm(d_img, axis=1, keepdims=True), 1e-9)
    if axis_points is None:
        front = v[open_v][np.argmax(v[open_v, 2])]
        low = v[open_v][v[open_v, 1] <= np.quantile(v[open_v, 1], 0.05)]
        neck = low.mean(axis=0)
    else:
        front, neck = (np.asarray(p, dtype=np.float64).reshape(3) for p in axis_points)
    a = neck - front
    a /= np.linalg.norm(a)
    e1 = np.array([1.0, 0.0, 0.0])
    e1 = e1 - a * (a @ e1)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e1, a)
    if e2[1] < 0:  # image up (model +y) must be +e2
        e2 = -e2
    rel = v - front
    d_axis = np.column_stack([rel @ e1, -(rel @ e2)])  # image axes: y down
    d_axis /= np.maximum(np.linalg.norm(d_axis, axis=1, keepdims=True), 1e-9)
    beta = _smoothstep(facing, FACING_AXIS, FACING_FILL)[:, None]
    d = beta * d_img + (1.0 - beta) * d_axis
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    # the neck goes to an outer band of the ring (painted skin), the rest of the back stays on
    # the ring (painted by row: hair above the eyes): s = 0 at the nose tip's height, 1 at the neck
    s = np.clip((front[1] - v[:, 1]) / max(front[1] - neck[1], 1e-9), 0.0, 1.0)
    band = NECK_BAND * ring
    fill_px = centre + (ring + band * _smoothstep(s, *NECK_S))[:, None] * d

    uv_px = weight[:, None] * proj + (1.0 - weight[:, None]) * fill_px

    # texture size: the photo plus a margin that holds the ring
    lo = np.minimum(uv_px.min(axis=0), centre - ring - band) - 4.0
    hi = np.maximum(uv_px.max(axis=0), centre + ring + band) + 4.0
    need = max(-lo[0], -lo[1], hi[0] - (w - 1), hi[1] - (h - 1), 0.0)
    margin = int(np.ceil(max(need, MIN_MARGIN_PX)))
    big_h = -(-(h + 2 * margin) // SIDE_MULTIPLE) * SIDE_MULTIPLE
    big_w = -(-(w + 2 * margin) // SIDE_MULTIPLE) * SIDE_MULTIPLE

    # colour blocks in the top-left corner (outside the ring by construction of the margin)
    teeth_px = np.array([_BLOCK / 2 - margin, _BLOCK / 2 - margin]) - 0.5
    cavity_px = teeth_px + np.array([_BLOCK, 0.0])
    uv_px[teeth] = teeth_px
    uv_px[cavity] = cavity_px

    # fill colours and the texture image
    skin, hair = sample_fill_colours(photo, fp_px)
    y_eye = _mean_y(fp_px, ("3.7", "3.12"), default=0.4 * h)
    y_mouth = _mean_y(fp_px, ("8.3", "8.4"), default=0.7 * h)
    # outer band -> skin; computed on a coarse grid (the field is smooth) and scaled up
    step = 8
    gy = np.arange(0, big_h + step, step, dtype=np.float64) - margin
    gx = np.arange(0, big_w + step, step, dtype=np.float64) - margin
    rho = np.hypot(gx[None, :] - centre[0], gy[:, None] - centre[1])
    outer = _smoothstep(rho, ring + 0.3 * band, ring + 0.7 * band)[..., None]
    t_g = np.clip((gy - y_eye) / max(y_mouth - y_eye, 1.0), 0.0, 1.0)[:, None, None]
    row_rgb = (1.0 - t_g) * np.array(hair, float) + t_g * np.array(skin, float)
    coarse = (1.0 - outer) * row_rgb + outer * np.array(skin, float)
    coarse = np.clip(np.round(coarse), 0, 255).astype(np.uint8)
    image = cv2.resize(coarse, (len(gx) * step, len(gy) * step),
                       interpolation=cv2.INTER_LINEAR)[:big_h, :big_w].copy()

    if filled_faces is None:
        filled_faces = ~blocked[f].any(axis=1)
    w_face = weight[f]
    keep = np.asarray(filled_faces, bool) & (w_face.max(axis=1) > 0.0)
    tri, tri_w = f[keep], w_face[keep].mean(axis=1)
    if len(tri):
        # the photo's weight over the image: each triangle painted with its mean vertex weight,
        # then smoothed, so the photo fades out where the mesh's photo weight does
        tri_px = proj[tri] + margin
        sigma = max(float(FEATHER_PX), FEATHER_FRACTION * radius)
        pad = int(np.ceil(3 * sigma)) + 2
        x0 = int(max(np.floor(tri_px[..., 0].min()) - pad, margin))
        y0 = int(max(np.floor(tri_px[..., 1].min()) - pad, margin))
        x1 = int(min(np.ceil(tri_px[..., 0].max()) + pad + 1, margin + w))
        y1 = int(min(np.ceil(tri_px[..., 1].max()) + pad + 1, margin + h))
        if x1 > x0 and y1 > y0:
            levels = _region_weights(tri_px - [x0, y0], tri_w, (y1 - y0, x1 - x0))
            # a kernel of +-3 sigma (the 0.3 % of the weight beyond is below a grey level)
            ksize = 2 * int(np.ceil(3.0 * sigma)) + 1
            alpha = cv2.GaussianBlur(levels.astype(np.float32) * np.float32(1.0 / 255.0),
                                     (ksize, ksize), sigma)
            crop = photo[y0 - margin : y1 - margin, x0 - margin : x1 - margin]
            fill = image[y0:y1, x0:x1]
            image[y0:y1, x0:x1] = cv2.blendLinear(
                np.ascontiguousarray(crop), np.ascontiguousarray(fill), alpha,
                np.float32(1.0) - alpha,
            )
    image[:_BLOCK, :_BLOCK] = TEETH_RGB
    image[:_BLOCK, _BLOCK : 2 * _BLOCK] = CAVITY_RGB

    uv = np.column_stack(
        [(uv_px[:, 0] + margin + 0.5) / big_w, 1.0 - (uv_px[:, 1] + margin + 0.5) / big_h]
    )
    uv = np.clip(uv, 0.0, 1.0)
    uv.setflags(write=False)
    image.setflags(write=False)
    weight.setflags(write=False)
    return Texture(image, uv, margin, weight, skin, hair)


def _mean_y(fp_px: Mapping[str, np.ndarray], ids: tuple[str, ...], *, default: float) -> float:
    ys = [float(np.asarray(fp_px[i])[1]) for i in ids if i in fp_px]
    return float(np.mean(ys)) if ys else float(default)
