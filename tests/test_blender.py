"""The Blender (Cycles) backend against the default OpenGL backend, and its place in the pipeline.

Needs the ``blender`` extra (``bpy``, which pins numpy<2); CI builds a second
environment with it (``.ci/run``). Without it these tests are skipped, except
the one that checks the error a user without the extra gets.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import sys

import numpy as np
import pytest

from activescene.cli import main
from activescene.data.generate import generate
from activescene.data.read import read_scenes
from activescene.errors import ConfigError
from activescene.render.base import RenderConfig, make_renderer
from activescene.scene import sample_scene
from conftest import check_object_hues, tiny_dataset_config, tiny_scene_config

HAVE_BPY = importlib.util.find_spec("bpy") is not None and importlib.util.find_spec("OpenEXR") is not None
needs_bpy = pytest.mark.skipif(not HAVE_BPY, reason="bpy not installed: pip install 'activescene[blender]'")
CONFIG = tiny_scene_config(resolution=48, views=4)
SCENES = [("occluded", 0), ("clear", 1), ("occluded", 2)]
FAST = RenderConfig(backend="blender", samples=4, blender_device="cpu")


def test_missing_bpy_fails_with_the_install_command(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "bpy", None)  # import bpy now raises ImportError
    with pytest.raises(ConfigError, match=r"pip install 'activescene\[blender\]'"):
        make_renderer(RenderConfig(backend="blender"))
    code = main(
        [
            "generate",
            "--out",
            str(tmp_path),
            "--split",
            "clear",
            "--part",
            "test",
            "--scenes",
            "1",
            "--renderer",
            "blender",
            "--quiet",
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "activescene[blender]" in err
    assert not any(tmp_path.rglob("*.tar")), "nothing may be written before the renderer is known to work"


@pytest.fixture(scope="module")
def renders(gl_renderer):  # only requested by tests marked needs_bpy, which skip before it is built
    blender = make_renderer(RenderConfig(backend="blender", samples=16, blender_device="cpu"))
    out = []
    try:
        for split, index in SCENES:
            scene = sample_scene(CONFIG, 11, split, "train", index)
            out.append((scene, gl_renderer.render(scene), blender.render(scene)))
    finally:
        blender.close()
    return out


@pytest.mark.blender
@needs_bpy
def test_blender_geometry_agrees_with_opengl(renders):
    for scene, gl, bl in renders:
        assert bl.rgb.shape == gl.rgb.shape and bl.rgb.dtype == np.uint8
        assert bl.depth.dtype == np.float32 and bl.mask.dtype == np.uint8
        both = (gl.depth > 0) & (bl.depth > 0)
        mae = np.abs(gl.depth - bl.depth)[both].mean()
        assert mae <= 1e-3, f"{scene.id}: depth MAE {mae * 1000:.3f} mm"
        assert ((gl.depth > 0) == (bl.depth > 0)).mean() >= 0.99, f"{scene.id}: sky pixels disagree"
        agree = (gl.mask == bl.mask).mean()
        assert agree >= 0.99, f"{scene.id}: masks agree on {agree:.2%} of pixels"
        assert set(np.unique(gl.mask)) == set(np.unique(bl.mask))
        # The footprint alone is geometry, from the exact ray caster: within the rasteriser's facet error.
        assert np.abs(gl.solo_pixels - bl.solo_pixels).sum() <= 0.02 * bl.solo_pixels.sum() + 4


@pytest.mark.blender
@needs_bpy
def test_blender_object_colours_have_the_right_hue(renders):
    seen = set()
    for scene, _, bl in renders:
        # Path-traced light has colour bleeding from the walls, hence a wider tolerance.
        seen |= check_object_hues(scene, bl, tolerance=0.08, max_grey_saturation=0.2)
    assert len(seen) >= 4


@pytest.mark.blender
@needs_bpy
def test_blender_lighting_is_physical(renders):
    """Shadows fall where the rasteriser's do, and the sky seen by the camera keeps its colour."""
    checked = 0
    for scene, gl, bl in renders:
        sky = (gl.depth == 0) & (bl.depth == 0)
        if sky.any():  # but for pixels on the top edge of a wall, whose few samples may hit it
            assert np.percentile(np.abs(bl.rgb[sky].astype(int) - gl.rgb[sky]).max(-1), 99) <= 2
        # The rasteriser's floor is ambient only in shadow and much brighter in the sun: split it there.
        floor = (gl.mask == 0) & (bl.mask == 0) & (gl.depth > 0)
        gl_lum, bl_lum = gl.rgb.astype(float).mean(-1)[floor], bl.rgb.astype(float).mean(-1)[floor]
        shadow = gl_lum < (gl_lum.min() + gl_lum.max()) / 2
        if shadow.sum() >= 20 and (~shadow).sum() >= 20:
            ratio = bl_lum[shadow].mean() / bl_lum[~shadow].mean()
            assert ratio < 0.8, f"{scene.id}: Cycles' floor in the rasteriser's shadows is {ratio:.2f} of the lit"
            checked += 1
    assert checked >= 1


@pytest.mark.blender
@needs_bpy
def test_blender_renders_are_deterministic():
    scene = sample_scene(tiny_scene_config(resolution=32, views=2), 3, "occluded", "test", 0)
    a = make_renderer(FAST)
    b = make_renderer(dataclasses.replace(FAST, blender_threads=1))
    try:
        first, again, one_thread = a.render(scene), a.render(scene), b.render(scene)
    finally:
        a.close()
        b.close()
    for x in (again, one_thread):
        assert np.array_equal(first.rgb, x.rgb) and np.array_equal(first.depth, x.depth)
        assert np.array_equal(first.mask, x.mask)


@pytest.mark.blender
@needs_bpy
def test_blender_shards_work_downstream(tmp_path):
    """``generate --renderer blender`` writes the same shards: they verify and read like any other."""
    config = tiny_dataset_config(render=FAST)
    manifest = generate(tmp_path, "occluded", "test", 2, config=config, progress=False)
    assert manifest["complete"] and manifest["config"]["render"]["backend"] == "blender"
    assert main(["verify", str(tmp_path / "occluded" / "test")]) == 0
    records = list(read_scenes(tmp_path / "occluded" / "test"))
    assert len(records) == 2
    rec = records[0]
    assert rec.rgb.shape == (4, 32, 32, 3) and rec.depth.shape == (4, 32, 32)
    ids = {o["id"] for o in rec.meta["objects"]}
    assert set(np.unique(rec.mask)) - {0, 255} <= ids


@pytest.mark.blender
@needs_bpy
def test_blender_draws_the_extended_world_and_meshes_as_opengl_does(gl_renderer, tmp_path):
    """The sphere, the torus, the pyramid and a catalogue's mesh: Cycles' masks and depths agree with OpenGL's
    (the same triangles go to both)."""
    trimesh = pytest.importorskip("trimesh", reason="mesh shapes need the meshes extra (trimesh)")
    trimesh.creation.box(extents=(1.0, 2.0, 4.0)).export(tmp_path / "slab.obj")
    (tmp_path / "c.json").write_text(
        '{"name": "boxes", "shapes": ["sphere", "torus", "pyramid", {"name": "slab", "mesh": "slab.obj"}]}'
    )
    blender = make_renderer(FAST)
    try:
        for world in ({"world": "extended"}, {"catalogue": str(tmp_path / "c.json")}):
            config = dataclasses.replace(CONFIG, **world)
            scene = sample_scene(config, 5, "clear", "val", 0)
            gl, bl = gl_renderer.render(scene), blender.render(scene)
            assert (gl.mask == bl.mask).mean() >= 0.99, scene.world.name
            both = (gl.depth > 0) & (bl.depth > 0)
            assert np.abs(gl.depth - bl.depth)[both].mean() <= 1e-3, scene.world.name
    finally:
        blender.close()
