"""Appearance randomisation of the OpenGL backend: the look changes, the geometry and the scene do not."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from activescene.errors import ConfigError
from activescene.render.appearance import (
    RANDOMISED,
    Appearance,
    AppearanceConfig,
    add_noise,
    add_pixel_noise,
    draw,
    dress,
)
from activescene.render.base import RenderConfig
from activescene.scene import sample_scene
from activescene.scene.types import Scene
from conftest import tiny_scene_config

CONFIG = tiny_scene_config(resolution=48, views=4)


@pytest.fixture(scope="module")
def scene():
    return sample_scene(CONFIG, 5, "occluded", "val", 1)


def identity(objects: int, **changes) -> Appearance:
    """The plain look written as an appearance, with ``changes``."""
    plain = dict(
        sun=1.0,
        sun_colour=(1.0, 1.0, 1.0),
        ambient=1.0,
        sky=0.0,
        bounce=0.0,
        shadow_blur=1.0,
        specular=1.0,
        shininess=1.0,
        exposure=1.0,
        gamma=1.0,
        object_albedo=((1.0, 1.0, 1.0),) * objects,
        room_albedo=(1.0, 1.0, 1.0),
        pixel_noise=0.0,
    )
    return Appearance(**{**plain, **changes})


def with_look(scene: Scene, look: Appearance) -> Scene:
    return dataclasses.replace(scene, appearance=look.to_dict())


def test_the_plain_look_leaves_the_scene_as_it_was(scene):
    assert not AppearanceConfig().randomised and RANDOMISED.randomised
    assert dress(scene, AppearanceConfig()) is scene
    assert "appearance" not in scene.to_dict()  # a plain dataset's JSON is what it always was


def test_draws_are_seeded_within_their_ranges_and_round_trip(scene):
    a = draw(RANDOMISED, scene.seed, len(scene.objects))
    assert a == draw(RANDOMISED, scene.seed, len(scene.objects))
    assert a != draw(RANDOMISED, scene.seed + 1, len(scene.objects))
    for name in AppearanceConfig.RANGES:
        lo, hi = getattr(RANDOMISED, name)
        assert lo <= getattr(a, name) <= hi, name
    gains = np.asarray(a.object_albedo + (a.room_albedo,))
    assert gains.shape == (len(scene.objects) + 1, 3)
    assert np.all(np.abs(gains - 1.0) <= RANDOMISED.albedo)
    assert np.isclose(np.mean(a.sun_colour), 1.0)
    dressed = dress(scene, RANDOMISED)
    back = Scene.from_dict(json.loads(json.dumps(dressed.to_dict())))
    assert back == dressed and Appearance.from_dict(back.appearance, objects=len(scene.objects)) == a
    # Only the look is drawn: objects, cameras and light are the plain scene's.
    assert dataclasses.replace(dressed, appearance=None) == scene


def test_randomised_look_changes_colour_never_geometry(gl_renderer, scene):
    plain = gl_renderer.render(scene)
    dressed = dress(scene, RANDOMISED)
    a, b = gl_renderer.render(dressed), gl_renderer.render(dressed)
    assert np.array_equal(a.rgb, b.rgb), "the same scene renders to the same bytes"
    assert not np.array_equal(a.rgb, plain.rgb)
    for name in ("depth", "mask", "solo_pixels"):
        assert np.array_equal(getattr(a, name), getattr(plain, name)), name
    sky = plain.depth == 0
    assert sky.any() and np.array_equal(a.rgb[sky], plain.rgb[sky]), "the sky is not part of the look"


def test_the_look_shader_at_the_plain_values_draws_the_plain_look(gl_renderer, scene):
    plain = gl_renderer.render(scene).rgb.astype(int)
    same = gl_renderer.render(with_look(scene, identity(len(scene.objects)))).rgb.astype(int)
    assert np.abs(same - plain).max() <= 1


def test_each_value_does_what_it_says(gl_renderer, scene):
    n = len(scene.objects)
    plain = gl_renderer.render(scene)
    hit = plain.depth > 0
    base = plain.rgb.astype(float)

    def look(**changes):
        return gl_renderer.render(with_look(scene, identity(n, **changes))).rgb.astype(float)

    brighter = look(exposure=1.3)
    assert np.all(brighter[hit] >= base[hit] - 1) and (brighter[hit] - base[hit]).mean() > 5
    lifted = look(gamma=0.8)  # below 1 raises every value under white
    assert (lifted[hit] - base[hit]).mean() > 5
    # Light from the sky is blue: surfaces gain more blue than red.
    sky = look(sky=0.5) - base
    assert sky[hit][:, 2].mean() > sky[hit][:, 0].mean() > 0
    # Light from below reaches faces that turn down, never the floor (which faces up).
    bounce = look(bounce=1.0) - base
    assert bounce[hit].mean() >= 0
    # One object's albedo gain changes that object's pixels and no others.
    gains = [(1.0, 1.0, 1.0)] * n
    gains[0] = (0.5, 0.5, 0.5)
    darker = look(object_albedo=tuple(gains))
    first = plain.mask == scene.objects[0].id
    assert first.any() and (darker[first] < base[first] - 1).any()
    assert np.array_equal(darker[~first], base[~first])
    softer = look(shadow_blur=4.0)
    changed = np.abs(softer - base).max(-1) > 0
    assert 0 < changed.mean() < 0.25, "softer shadows change only the pixels near shadow edges"


def test_reflection_mirrors_the_sky_most_at_grazing_angles(gl_renderer, scene):
    from activescene.scene.world import SKY_RGB

    n = len(scene.objects)
    plain = gl_renderer.render(scene)
    base = plain.rgb.astype(float)
    mirrored = gl_renderer.render(with_look(scene, identity(n, reflection=1.0))).rgb.astype(float)
    # The cameras look down at the floor at a grazing angle, and a ray mirrored there points up at the sky: the
    # room (mostly its dark floor) takes the sky's colour, blue more than red, as Cycles' floor does.
    floor = (plain.mask == 0) & (plain.depth > 0)
    gain = (mirrored - base)[floor].mean(0)
    assert floor.any() and gain[2] > gain[0] > 2, gain
    sky = np.asarray(SKY_RGB) / max(SKY_RGB)
    assert np.corrcoef(gain, sky)[0, 1] > 0.9, "the floor gains the sky's colour"
    # A face seen head on mirrors only F0 = 4%: it changes far less than one seen edge on.
    objects = (plain.mask > 0) & (plain.mask < 255)
    change = np.abs(mirrored - base).sum(-1)
    assert change[objects].mean() < change[floor].mean()
    assert np.array_equal(mirrored[plain.depth == 0], base[plain.depth == 0]), "the sky itself is not a surface"


def test_reflection_is_drawn_last_and_left_out_of_the_json_when_off(scene):
    without = dataclasses.replace(RANDOMISED, reflection=(0.0, 0.0))  # the first randomisation (configs/looks-v1.yaml)
    a, b = draw(without, scene.seed, len(scene.objects)), draw(RANDOMISED, scene.seed, len(scene.objects))
    assert a.reflection == 0.0 and 0.0 <= b.reflection <= 1.0
    assert dataclasses.replace(b, reflection=0.0) == a, "the values drawn before it are the ones drawn without it"
    assert "reflection" not in a.to_dict(), "a look without it writes the JSON it wrote before"
    assert Appearance.from_dict(b.to_dict(), objects=len(scene.objects)) == b
    assert Appearance.from_dict(a.to_dict(), objects=len(scene.objects)) == a


def test_pixel_noise_is_the_readers_with_the_asked_spread_and_leaves_the_sky(gl_renderer, scene):
    plain = gl_renderer.render(scene)
    look = with_look(scene, identity(len(scene.objects), pixel_noise=8.0))
    rendered = gl_renderer.render(look)
    assert np.array_equal(rendered.rgb, plain.rgb), "the renderer stores the noiseless image"
    meta = look.to_dict()
    noisy = add_pixel_noise(rendered.rgb, rendered.depth, meta, "x.json")
    assert np.array_equal(noisy, add_pixel_noise(rendered.rgb, rendered.depth, meta, "x.json")), "seeded"
    other = add_pixel_noise(rendered.rgb, rendered.depth, {**meta, "seed": meta["seed"] + 1}, "x.json")
    assert not np.array_equal(noisy, other)
    hit = plain.depth > 0
    diff = noisy.astype(float) - plain.rgb
    mid = hit[..., None] & (plain.rgb > 40) & (plain.rgb < 215)  # away from clipping at black and white
    assert abs(diff[mid].std() - 8.0) < 0.5 and abs(diff[mid].mean()) < 0.3
    assert np.array_equal(noisy[~hit], plain.rgb[~hit])
    rgb = np.full((1, 2, 2, 3), 100, np.uint8)
    assert np.array_equal(add_noise(rgb, np.ones((1, 2, 2), bool), 0.0, 1), rgb)
    # A part written when the noise was stored records ``noise``, not ``pixel_noise``: read as it is.
    legacy = {**meta, "appearance": {k if k != "pixel_noise" else "noise": v for k, v in meta["appearance"].items()}}
    assert add_pixel_noise(rendered.rgb, rendered.depth, legacy, "x.json") is rendered.rgb
    for bad in (-1.0, 100.0, "loud", True):
        broken = {**meta, "appearance": {**meta["appearance"], "pixel_noise": bad}}
        with pytest.raises(ConfigError, match=r"x\.json: appearance\.pixel_noise"):
            add_pixel_noise(rendered.rgb, rendered.depth, broken, "x.json")


def test_a_manifest_of_stored_noise_still_reads_and_both_names_are_refused():
    from activescene.config import from_dict

    legacy = {**{k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(RANDOMISED).items()}}
    legacy["noise"] = legacy.pop("pixel_noise")
    assert from_dict(AppearanceConfig, legacy, "render.appearance") == RANDOMISED
    with pytest.raises(ConfigError, match=r"render\.appearance: both noise and pixel_noise"):
        from_dict(AppearanceConfig, {**legacy, "pixel_noise": [0.0, 1.0]}, "render.appearance")
    meta = {"seed": 3, "appearance": {"noise": 4.0, "pixel_noise": 4.0}}
    with pytest.raises(ConfigError, match="both noise .* and pixel_noise"):
        add_pixel_noise(np.zeros((1, 2, 2, 3), np.uint8), np.ones((1, 2, 2)), meta, "x.json")
    rgb = np.full((1, 2, 2, 3), 100, np.uint8)
    numpy_typed = {"seed": np.int64(3), "appearance": {"pixel_noise": np.float32(4.0)}}
    plain_typed = {"seed": 3, "appearance": {"pixel_noise": 4.0}}
    assert np.array_equal(
        add_pixel_noise(rgb, np.ones((1, 2, 2)), numpy_typed, "x"),
        add_pixel_noise(rgb, np.ones((1, 2, 2)), plain_typed, "x"),
    )


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"sun": (1.2, 0.8)}, "render.appearance.sun"),
        ({"exposure": (0.0, 1.0)}, "render.appearance.exposure"),
        ({"pixel_noise": (0.0, 100.0)}, "render.appearance.pixel_noise"),
        ({"albedo": 0.9}, "render.appearance.albedo"),
        ({"gamma": (float("nan"), 1.0)}, "render.appearance.gamma"),
        ({"reflection": (0.0, 30.0)}, "render.appearance.reflection"),
    ],
)
def test_bad_ranges_are_refused_by_name(changes, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        RenderConfig(appearance=dataclasses.replace(RANDOMISED, **changes)).validate()


def test_only_opengl_randomises(scene):
    with pytest.raises(ConfigError, match="only the opengl backend"):
        RenderConfig(backend="raycast", appearance=RANDOMISED).validate()
    from activescene.render.raycast import RaycastRenderer

    with pytest.raises(ConfigError, match=f"scene {scene.id}.*randomised appearance"):
        RaycastRenderer().render(dress(scene, RANDOMISED))


@pytest.mark.parametrize(
    "change, field",
    [
        ({"pixel_noise": "loud"}, "pixel_noise"),
        ({"exposure": -1.0}, "exposure"),
        ({"gamma": 0.0}, "gamma"),
        ({"sun_colour": [1.0, 1.0]}, "sun_colour"),
        ({"object_albedo": [[1.0, 1.0, 1.0]]}, "object_albedo"),
        ({"sky": True}, "sky"),
        ({"reflection": -0.5}, "reflection"),
        ({"reflection": 30.0}, "reflection"),
    ],
)
def test_a_scene_with_a_bad_appearance_names_the_field(gl_renderer, scene, change, field):
    record = {**draw(RANDOMISED, scene.seed, len(scene.objects)).to_dict(), **change}
    with pytest.raises(ConfigError, match=rf"scene {scene.id}\.appearance\.{field}"):
        gl_renderer.render(dataclasses.replace(scene, appearance=record))
    missing = draw(RANDOMISED, scene.seed, len(scene.objects)).to_dict()
    del missing["pixel_noise"]
    with pytest.raises(ConfigError, match=rf"scene {scene.id}\.appearance: expected the fields"):
        gl_renderer.render(dataclasses.replace(scene, appearance=missing))


def test_a_randomised_part_holds_the_plain_parts_scenes_with_their_looks(tmp_path):
    from activescene.data.generate import generate
    from activescene.data.manifest import part_dir
    from activescene.data.read import read_scenes
    from conftest import tiny_dataset_config

    plain = tiny_dataset_config()
    looks = dataclasses.replace(plain, render=dataclasses.replace(plain.render, appearance=RANDOMISED))
    parts = {}
    for name, config in (("plain", plain), ("looks", looks), ("again", looks)):
        generate(tmp_path / name, "occluded", "val", 3, config, base_seed=2, progress=False)
        parts[name] = list(read_scenes(part_dir(tmp_path / name, "occluded", "val")))
    for p, a, b in zip(parts["plain"], parts["looks"], parts["again"], strict=True):
        drawn = draw(RANDOMISED, a.meta["seed"], len(a.meta["objects"]))
        assert "appearance" not in p.meta and a.meta["appearance"] == drawn.to_dict()
        assert a.meta["objects"] == p.meta["objects"] and a.meta["views"] == p.meta["views"]
        assert np.array_equal(a.depth, p.depth) and np.array_equal(a.mask, p.mask)
        assert not np.array_equal(a.rgb, p.rgb) and np.array_equal(a.rgb, b.rgb)
    looks = parts["looks"][0].meta["generator"]["config"]["render"]["appearance"]
    assert looks["pixel_noise"] == list(RANDOMISED.pixel_noise)
    # The shard stores the noiseless image; what is read is it plus the scene's own noise.
    from activescene.data.codec import _decode_png
    from activescene.data.read import iter_checked, list_shards

    shard = list_shards(part_dir(tmp_path / "looks", "occluded", "val"))[0]
    key, files = next(iter_checked(shard))
    record = parts["looks"][0]
    assert key == record.key and record.meta["appearance"]["pixel_noise"] > 0
    stored = _decode_png(files["rgb.png"], key).reshape(record.rgb.shape)
    assert not np.array_equal(stored, record.rgb)
    assert np.array_equal(add_pixel_noise(stored, record.depth, record.meta, key), record.rgb)
