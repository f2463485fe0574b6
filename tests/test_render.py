"""The OpenGL backend against the exact ray caster, and ground truth against geometry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from activescene.render import view_annotations
from activescene.scene import sample_scene
from conftest import check_object_hues, tiny_scene_config

CONFIG = tiny_scene_config(resolution=48, views=4)
SCENES = [("occluded", 0), ("clear", 1), ("occluded", 2)]


@pytest.fixture(scope="module", params=["ring", "free", "path"])
def renders(request, gl_renderer, ray_renderer):
    """Each rig's scenes drawn by both renderers: every ground-truth test below holds for free poses too."""
    config = dataclasses.replace(CONFIG, camera=dataclasses.replace(CONFIG.camera, rig=request.param))
    out = []
    for split, index in SCENES:
        scene = sample_scene(config, 11, split, "train", index)
        out.append((scene, gl_renderer.render(scene), ray_renderer.render(scene)))
    return out


def test_shapes_and_dtypes(renders):
    scene, gl, _ = renders[0]
    V, H, W = 4, 48, 48
    assert gl.rgb.shape == (V, H, W, 3) and gl.rgb.dtype == np.uint8
    assert gl.depth.shape == (V, H, W) and gl.depth.dtype == np.float32
    assert gl.mask.shape == (V, H, W) and gl.mask.dtype == np.uint8
    assert gl.solo_pixels.shape == (V, len(scene.objects))


def test_opengl_matches_the_ray_caster(renders):
    for scene, gl, ray in renders:
        both = (gl.depth > 0) & (ray.depth > 0)
        mae = np.abs(gl.depth - ray.depth)[both].mean()
        assert mae <= 1e-3, f"{scene.id}: depth MAE {mae * 1000:.3f} mm"
        assert (gl.mask == ray.mask).mean() >= 0.99
        assert ((gl.depth > 0) == (ray.depth > 0)).mean() >= 0.99
        assert set(np.unique(gl.mask)) == set(np.unique(ray.mask))
        # Footprints alone agree to the pixel but for silhouette facets.
        diff = np.abs(gl.solo_pixels - ray.solo_pixels).sum()
        assert diff <= 0.02 * ray.solo_pixels.sum() + 4
        # Same shading model; only the soft shadow-map edges differ.
        diff = np.abs(gl.rgb.astype(int) - ray.rgb).max(-1)
        assert diff.mean() < 3.0
        assert (diff > 40).mean() < 0.01, "shadows or shading disagree beyond edge pixels"


def test_scene_has_an_obstacle_in_the_mask(renders):
    scene, gl, ray = renders[0]
    assert scene.obstacle is not None and (gl.mask == 255).any() and (ray.mask == 255).any()
    scene, gl, _ = renders[1]
    assert scene.obstacle is None and not (gl.mask == 255).any()


def _back_project(scene, depth, v):
    cam = scene.camera
    K, pose = cam.K, cam.cam_to_world(v)
    H, W = depth.shape
    jj, ii = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    rays = np.stack([(jj - K[0, 2]) / K[0, 0], (ii - K[1, 2]) / K[1, 1], np.ones_like(jj)], -1)
    p_cam = rays * depth[..., None]
    return p_cam @ pose[:3, :3].T + pose[:3, 3]


def test_room_pixels_back_project_onto_floor_or_walls(renders):
    for scene, gl, _ in renders:
        for v in range(scene.camera.num_views):
            room = (gl.mask[v] == 0) & (gl.depth[v] > 0)
            p = _back_project(scene, gl.depth[v], v)[room]
            on_floor = np.abs(p[:, 2]) < 0.01
            on_wall = (np.abs(np.abs(p[:, :2]) - 3.0) < 0.01).any(1) & (p[:, 2] > -0.01) & (p[:, 2] < 1.51)
            assert (on_floor | on_wall).all(), (
                f"{scene.id} view {v}: {np.count_nonzero(~(on_floor | on_wall))} pixels off the room"
            )
            assert on_floor.any() and on_wall.any()


def test_object_pixels_back_project_inside_their_boxes(renders):
    for scene, gl, _ in renders:
        for v in range(scene.camera.num_views):
            p = _back_project(scene, gl.depth[v], v)
            for obj in scene.objects:
                pts = p[gl.mask[v] == obj.id]
                if len(pts) == 0:
                    continue
                # Within the object's bounding cylinder (radius 0.1 * sqrt 2) and height range, 1 cm slack.
                r = np.hypot(pts[:, 0] - obj.position[0], pts[:, 1] - obj.position[1])
                assert r.max() <= 0.1 * np.sqrt(2) + 0.01
                assert pts[:, 2].min() >= obj.position[2] - 0.01 and pts[:, 2].max() <= obj.position[2] + 0.21


def test_annotations_equal_projection_by_hand(renders):
    scene, gl, _ = renders[0]
    views = view_annotations(scene, gl)
    K = np.asarray(scene.to_dict()["camera"]["K"])
    for view in views:
        pose = np.asarray(view["cam_to_world"])
        for entry in view["objects"]:
            obj = scene.object_by_id(entry["id"])
            centre = np.array([*obj.position[:2], obj.position[2] + 0.1, 1.0])
            p = np.linalg.inv(pose) @ centre
            uvw = K @ p[:3]
            assert np.allclose(entry["uv"], uvw[:2] / uvw[2], atol=1e-9)
            assert np.isclose(entry["depth"], p[2])
            assert entry["pixels"] == int((gl.mask[view["index"]] == obj.id).sum())
            assert 0.0 <= entry["visible_fraction"] <= 1.0


def test_mask_at_projected_centre_is_the_object(renders):
    checked = 0
    for scene, gl, _ in renders:
        for view in view_annotations(scene, gl):
            for entry in view["objects"]:
                obj = scene.object_by_id(entry["id"])
                u, v = entry["uv"]
                if entry["visible_fraction"] < 1.0 or obj.shape == "hollow_cube" or not (0 <= u < 48 and 0 <= v < 48):
                    continue
                assert gl.mask[view["index"], int(v), int(u)] == obj.id
                checked += 1
    assert checked >= 5


def test_object_colours_have_the_right_hue(renders):
    seen = set()
    for scene, gl, _ in renders:
        seen |= check_object_hues(scene, gl)
    assert len(seen) >= 4


def test_rendering_does_not_depend_on_what_was_rendered_before(gl_renderer):
    from activescene.render.opengl import OpenGLRenderer

    scene = sample_scene(CONFIG, 5, "occluded", "test", 3)
    fresh = OpenGLRenderer()
    try:
        a = fresh.render(scene)
    finally:
        fresh.close()
    gl_renderer.render(sample_scene(CONFIG, 5, "clear", "test", 4))
    b = gl_renderer.render(scene)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth) and np.array_equal(a.mask, b.mask)


def test_views_split_over_several_atlas_passes(gl_renderer, ray_renderer):
    from activescene.render.opengl import OpenGLRenderer

    config = tiny_scene_config(resolution=20, views=9)
    scene = sample_scene(config, 0, "clear", "train", 4)
    small = OpenGLRenderer()
    small.max_size = 40  # a 2 x 2 atlas: the 9 views need three passes
    try:
        split = small.render(scene)
    finally:
        small.close()
    whole, ray = gl_renderer.render(scene), ray_renderer.render(scene)
    assert split.rgb.shape == (9, 20, 20, 3)
    assert np.array_equal(split.mask, whole.mask)
    assert np.allclose(split.depth, whole.depth, atol=1e-5)  # interpolation rounds by tile position
    assert np.array_equal(split.solo_pixels, whole.solo_pixels)
    assert (whole.mask == ray.mask).mean() >= 0.99


def test_uniform_walls_are_one_grey_and_the_ring_room_keeps_its_colours(gl_renderer):
    import colorsys

    config = dataclasses.replace(CONFIG, walls="uniform")
    uniform = sample_scene(config, 11, "clear", "train", 1)
    coloured = sample_scene(CONFIG, 11, "clear", "train", 1)
    assert uniform.objects == coloured.objects and "walls" not in coloured.to_dict()
    assert uniform.to_dict()["walls"] == "uniform"
    for scene, grey in ((uniform, True), (coloured, False)):
        out = gl_renderer.render(scene)
        p = np.concatenate(
            [
                _back_project(scene, out.depth[v], v)[(out.mask[v] == 0) & (out.depth[v] > 0)]
                for v in range(scene.camera.num_views)
            ]
        )
        rgb = np.concatenate([out.rgb[v][(out.mask[v] == 0) & (out.depth[v] > 0)] for v in range(4)]) / 255.0
        wall = p[:, 2] > 0.05  # room pixels above the floor
        saturation = np.array([colorsys.rgb_to_hsv(*c)[1] for c in rgb[wall]])
        if grey:
            assert saturation.max() < 0.05, "every wall pixel is grey"
        else:
            assert np.median(saturation) > 0.5, "the thesis's walls are coloured"
