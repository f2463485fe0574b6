"""The OpenGL backend's GLSL programs (``render/opengl.py``): every view of a scene in one instanced draw into
an atlas of tiles, Blinn-Phong under a sun with a shadow map (with the appearance terms of
``render/appearance.py`` compiled in under ``#define APPEARANCE``), per-object footprints, and the shadow pass.
``MAXV`` is filled in with the most views per draw."""

VIEW_BLOCK = """
layout(std140) uniform Views {
    mat4 world_to_cam[MAXV];
    vec4 tile[MAXV];      // atlas clip transform: x' = tile.x * x + tile.y * w, y' = tile.z * y + tile.w * w
    vec4 cam_pos[MAXV];
};
"""

VERTEX = (
    """
#version 330
#define MAXV %d
"""
    + VIEW_BLOCK
    + """
uniform vec4 proj;    // fx' , cx' , fy' , cy' in clip units
uniform vec2 depth_ab;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_albedo;
in float in_id;
in float in_slot;
out vec3 v_world;
out vec3 v_normal;
out vec3 v_albedo;
out float v_zcam;
flat out float v_id;
flat out float v_slot;
flat out int v_view;
void main() {
    int v = gl_InstanceID;
    vec4 pc = world_to_cam[v] * vec4(in_pos, 1.0);
    float z = pc.z;
    float xc = proj.x * pc.x + proj.y * z;
    float yc = -proj.z * pc.y + proj.w * z;
    gl_ClipDistance[0] = z + xc;
    gl_ClipDistance[1] = z - xc;
    gl_ClipDistance[2] = z + yc;
    gl_ClipDistance[3] = z - yc;
    vec4 t = tile[v];
    gl_Position = vec4(t.x * xc + t.y * z, t.z * yc + t.w * z, depth_ab.x * z + depth_ab.y, z);
    v_world = in_pos;
    v_normal = in_normal;
    v_albedo = in_albedo;
    v_zcam = z;
    v_id = in_id;
    v_slot = in_slot;
    v_view = v;
}
"""
)

SHADE = (
    """
#version 330
#define MAXV %d
"""
    + VIEW_BLOCK
    + """
uniform sampler2D shadow_map;
uniform mat4 light_mvp;
uniform vec3 light_dir;
uniform vec4 material;     // ambient, diffuse, specular, shininess
uniform float shadow_texel;
#ifdef APPEARANCE
uniform vec3 sun_rgb;      // the sun's colour times its strength (the highlight takes the colour, not the strength)
uniform vec3 sun_colour;
uniform vec3 sky_rgb;      // light from above: the sky's colour times its strength
uniform vec3 bounce_rgb;   // light from below: the floor's colour times its strength
uniform float blur;        // shadow filter radius, texels
uniform float exposure;
uniform float gamma;
uniform float reflection;  // gain on the Fresnel reflection of the surroundings (0: none)
uniform vec3 sky_seen;     // what a reflected ray sees above the horizon: the sky's colour
uniform vec3 floor_seen;   // ... and below it: the lit floor
#endif
in vec3 v_world;
in vec3 v_normal;
in vec3 v_albedo;
in float v_zcam;
flat in float v_id;
flat in float v_slot;
flat in int v_view;
layout(location = 0) out vec4 out_color;
layout(location = 1) out vec2 out_depth_id;

vec3 to_srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}

float sunlit(vec3 p, vec3 n) {
    // Normal offset against acne, then a small percentage-closer filter.
    vec4 q = light_mvp * vec4(p + n * 2.0 * shadow_texel, 1.0);
    vec3 s = q.xyz * 0.5 + 0.5;
    float lit = 0.0;
    for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy) {
#ifdef APPEARANCE
            float occluder = texture(shadow_map, s.xy + vec2(dx, dy) * blur * shadow_texel_uv()).r;
#else
            float occluder = texture(shadow_map, s.xy + vec2(dx, dy) * shadow_texel_uv()).r;
#endif
            lit += (s.z - 0.0005 <= occluder) ? 1.0 : 0.0;
        }
    return lit / 9.0;
}

void main() {
    vec3 n = normalize(v_normal);
    vec3 to_eye = normalize(cam_pos[v_view].xyz - v_world);
    if (dot(n, to_eye) < 0.0) n = -n;
    float ndl = max(dot(n, light_dir), 0.0);
    float lit = ndl > 0.0 ? sunlit(v_world, n) : 0.0;
    vec3 h = normalize(light_dir + to_eye);
    float spec = ndl > 0.0 ? pow(max(dot(n, h), 0.0), material.w) : 0.0;
#ifdef APPEARANCE
    vec3 light = material.x + sky_rgb * (0.5 + 0.5 * n.z) + bounce_rgb * (0.5 - 0.5 * n.z) + sun_rgb * (ndl * lit);
    // Schlick's Fresnel with F0 = 0.04; a rough surface's reflection of the sky and the floor, soft at the horizon.
    float grazing = 1.0 - max(dot(n, to_eye), 0.0);
    float grazing2 = grazing * grazing;  // the fifth power by products: llvmpipe's pow is an exp2 of a log2
    float fresnel = min(reflection * (0.04 + 0.96 * grazing2 * grazing2 * grazing), 1.0);
    vec3 mirrored = mix(floor_seen, sky_seen, smoothstep(-0.25, 0.25, reflect(-to_eye, n).z));
    vec3 c = exposure * ((1.0 - fresnel) * v_albedo * light + fresnel * mirrored
                         + sun_colour * (material.z * spec * lit));
    out_color = vec4(pow(to_srgb(c), vec3(gamma)), 1.0);
#else
    vec3 c = v_albedo * (material.x + material.y * ndl * lit) + material.z * spec * lit;
    out_color = vec4(to_srgb(c), 1.0);
#endif
    out_depth_id = vec2(v_zcam, v_id);
}
"""
)

COVERAGE = """
#version 330
flat in float v_slot;
uniform int first_slot;
layout(location = 0) out vec4 out0;
layout(location = 1) out vec4 out1;
layout(location = 2) out vec4 out2;
layout(location = 3) out vec4 out3;
layout(location = 4) out vec4 out4;
layout(location = 5) out vec4 out5;
layout(location = 6) out vec4 out6;
layout(location = 7) out vec4 out7;
vec4 pick(int k, int target) {
    return (k / 4 == target) ? vec4(equal(ivec4(k - 4 * target), ivec4(0, 1, 2, 3))) : vec4(0.0);
}
void main() {
    int k = int(v_slot + 0.5) - first_slot;
    out0 = pick(k, 0); out1 = pick(k, 1); out2 = pick(k, 2); out3 = pick(k, 3);
    out4 = pick(k, 4); out5 = pick(k, 5); out6 = pick(k, 6); out7 = pick(k, 7);
}
"""

SHADOW_VERTEX = """
#version 330
uniform mat4 light_mvp;
in vec3 in_pos;
void main() { gl_Position = light_mvp * vec4(in_pos, 1.0); }
"""
EMPTY_FRAGMENT = """
#version 330
void main() {}
"""
