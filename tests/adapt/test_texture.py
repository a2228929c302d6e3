"""The photo texture: UV = projection, the fill rule for what faces away, the colour blocks."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from mpeg4face.adapt.camera import Camera
from mpeg4face.adapt.texture import (
    CAVITY_RGB,
    FACING_FILL,
    FACING_PHOTO,
    TEETH_RGB,
    build_texture,
    sample_fill_colours,
    vertex_normals,
)

CAM = Camera(1000.0, 2000.0, 1.0, 160.0, 170.0, (320, 340))


def _head():
    """An ellipsoid 'head' (skin) plus a small box standing in for the teeth."""
    sph = trimesh.creation.icosphere(subdivisions=3)
    v = np.asarray(sph.vertices) * np.array([75.0, 110.0, 95.0])
    f = np.asarray(sph.faces)
    box = trimesh.creation.box(extents=(30.0, 6.0, 8.0))
    bv = np.asarray(box.vertices) + np.array([0.0, -50.0, 60.0])
    faces = np.concatenate([f, np.asarray(box.faces) + len(v)])
    verts = np.concatenate([v, bv])
    teeth = np.zeros(len(verts), bool)
    teeth[len(v):] = True
    return verts, faces, teeth


def _photo():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, size=(340, 320, 3), dtype=np.uint8)


def _fps(verts):
    # fake feature points for colour sampling (pixels)
    return {"3.7": np.array([200.0, 150.0]), "3.12": np.array([120.0, 150.0]),
            "8.3": np.array([185.0, 240.0]), "8.4": np.array([135.0, 240.0]),
            "11.1": np.array([160.0, 80.0]), "4.1": np.array([175.0, 130.0]),
            "4.2": np.array([145.0, 130.0])}


def _sample(image, uv):
    h, w = image.shape[:2]
    x = np.clip(np.floor(uv[:, 0] * w).astype(int), 0, w - 1)
    y = np.clip(np.floor((1.0 - uv[:, 1]) * h).astype(int), 0, h - 1)
    return image[y, x], x, y


def _off_fill_line(tex, colour):
    """Distance (max over RGB) of each colour from the hair-to-skin segment."""
    hair, skin = np.array(tex.hair_rgb, float), np.array(tex.skin_rgb, float)
    c = colour.astype(float)
    lam = np.clip((c - hair) @ (skin - hair) / ((skin - hair) @ (skin - hair)), 0, 1)
    return np.abs(c - (hair + lam[:, None] * (skin - hair))).max(axis=1)


def test_vertex_normals_of_a_sphere_point_outward():
    sph = trimesh.creation.icosphere(subdivisions=2)
    n = vertex_normals(sph.vertices, sph.faces)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.einsum("ij,ij->i", n, sph.vertices).min() > 0.99


def test_uv_range_and_photo_vertices_map_to_their_projection():
    verts, faces, teeth = _head()
    tex = build_texture(verts, faces, CAM, _photo(), _fps(verts), teeth_vertices=teeth)
    assert tex.uv.shape == (len(verts), 2)
    assert tex.uv.min() >= 0.0 and tex.uv.max() <= 1.0
    h, w = tex.image.shape[:2]
    assert (h, w) == (340 + 2 * tex.margin_px, 320 + 2 * tex.margin_px)
    photo_v = tex.photo_weight >= 1.0
    assert photo_v.sum() > 100
    np.testing.assert_allclose(tex.pixels_of_uv(tex.uv[photo_v]), CAM.project(verts[photo_v]),
                               atol=1e-9)
    # and the texture holds the photo there: pixel centres of the photo sit inside the texture
    m = tex.margin_px
    np.testing.assert_array_equal(tex.image[m + 170, m + 160], _photo()[170, 160])


def test_fill_rule_back_vertices_get_the_fill_colour_not_the_face():
    verts, faces, teeth = _head()
    tex = build_texture(verts, faces, CAM, _photo(), _fps(verts), teeth_vertices=teeth)
    n = vertex_normals(verts, faces)
    facing = np.einsum("ij,ij->i", n, CAM.view_directions(verts))
    skin = ~teeth
    assert np.all(tex.photo_weight[skin & (facing >= FACING_PHOTO)] == 1.0)
    back = skin & (facing <= FACING_FILL)
    assert np.all(tex.photo_weight[back] == 0.0)
    assert back.sum() > 300  # the back half of the ellipsoid
    # every back vertex and every all-back triangle's centroid samples a fill pixel: a blend of
    # the sampled hair and skin colours (the noise photo's pixels are almost never on that line)
    tri = faces[back[faces].all(axis=1)]
    # a closed surface must have one point where the fill direction turns all the way round
    # (topology); the rule puts it where the nose-to-neck axis leaves the surface, the bottom
    low = np.linalg.norm(verts[tri].mean(axis=1) - [0.0, -110.0, 0.0], axis=1) < 20.0
    assert low.sum() <= 20  # of ~700 back triangles
    tri = tri[~low]
    uv = np.concatenate([tex.uv[back], tex.uv[tri].mean(axis=1)])
    colour, _, _ = _sample(tex.image, uv)
    assert _off_fill_line(tex, colour).max() <= 2.0
    # and photo pixels are off that line: the check can fail
    c2, _, _ = _sample(tex.image, tex.uv[skin & (tex.photo_weight >= 1.0)])
    assert np.median(_off_fill_line(tex, c2)) > 20
    # back UVs lie outside the photo-textured region (beyond the projected head)
    proj_front = CAM.project(verts[skin & (tex.photo_weight >= 1.0)])
    centre = proj_front.mean(axis=0)
    r_front = np.linalg.norm(proj_front - centre, axis=1).max()
    r_back = np.linalg.norm(tex.pixels_of_uv(tex.uv[back]) - centre, axis=1)
    assert r_back.min() > r_front


def test_fill_colours_are_the_sampled_skin_and_hair():
    photo = np.zeros((340, 320, 3), np.uint8)
    photo[:] = (200, 150, 120)  # skin everywhere
    photo[:110] = (40, 30, 20)  # hair at the top
    verts, faces, teeth = _head()
    skin, hair = sample_fill_colours(photo, _fps(verts))
    assert skin == (200, 150, 120) and hair == (40, 30, 20)
    tex = build_texture(verts, faces, CAM, photo, _fps(verts), teeth_vertices=teeth)
    m = tex.margin_px
    # on the ring (the back of the head): hair above the eye line, skin below the mouth
    back = ~teeth & (tex.photo_weight <= 0.0) & (verts[:, 1] > 60.0)
    colour, _, _ = _sample(tex.image, tex.uv[back])
    assert np.abs(colour.astype(int) - (40, 30, 20)).max() <= 2
    neck = ~teeth & (tex.photo_weight <= 0.0) & (verts[:, 1] < -100.0)
    colour, _, _ = _sample(tex.image, tex.uv[neck])
    assert np.abs(colour.astype(int) - (200, 150, 120)).max() <= 2
    assert tuple(tex.image[m + 300, m + 2]) == (200, 150, 120)  # the photo itself (skin)


def test_teeth_and_cavity_blocks():
    verts, faces, teeth = _head()
    cavity = np.zeros(len(verts), bool)
    cavity[np.flatnonzero(teeth)[:4]] = True
    teeth = teeth & ~cavity
    tex = build_texture(verts, faces, CAM, _photo(), _fps(verts), teeth_vertices=teeth,
                        cavity_vertices=cavity)
    colour, _, _ = _sample(tex.image, tex.uv[teeth])
    assert np.all(colour == TEETH_RGB)
    colour, _, _ = _sample(tex.image, tex.uv[cavity])
    assert np.all(colour == CAVITY_RGB)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (400.0, 0.0)])
def test_head_beyond_the_photo_edge_still_gets_a_valid_texture(offset):
    verts, faces, teeth = _head()
    cam = Camera(1000.0, 2000.0, 1.0, 160.0 + offset[0], 170.0 + offset[1], (320, 340))
    tex = build_texture(verts, faces, cam, _photo(), _fps(verts), teeth_vertices=teeth)
    assert tex.uv.min() >= 0.0 and tex.uv.max() <= 1.0
    assert np.isfinite(tex.uv).all()
