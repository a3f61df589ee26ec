// Fragment stage: per-pixel lighting (Phong shading) or the interpolated colour; depth cue; float out.
// TEXTURED: I = texel(uv) * coefficient + specular, the coefficient and the specular colour per
// face (flat), interpolated (Gouraud) or per pixel (Phong); the texel per pixel in every mode.

#if defined(SHADING_GOURAUD)
#define LIGHT_VARYING centroid noperspective in
#else
#define LIGHT_VARYING flat in
#endif

#if defined(SHADING_PHONG)
in vec3 v_position;
in vec3 v_normal;
#ifdef MATERIALS
flat in float v_material;
in vec3 v_tint;
#endif
#else
LIGHT_VARYING vec3 v_color;         // I, or TEXTURED the coefficient of the texel
#ifdef TWO_SIDED
LIGHT_VARYING vec3 v_color_back;
#endif
#ifdef TEXTURED
LIGHT_VARYING vec3 v_specular;      // the specular colour, never textured
#ifdef TWO_SIDED
LIGHT_VARYING vec3 v_specular_back;
#endif
#endif
#endif

#ifdef TEXTURED
centroid in vec2 v_uv;              // perspective-correct
uniform sampler2D u_texture;        // the part's base-colour texture: SRGB8_ALPHA8, so texels are linear
uniform vec2 u_mirror;              // 1 along an axis that mirrors (folded here; its sampler clamps)

// Od's texel at ``uv`` (glTF convention: v = 0 is the image's top row, uploaded first), alpha in w.
// MIRRORED_REPEAT folds the coordinate (equal to mirroring the texel index, also when filtered);
// the gradients are the unfolded coordinate's, so the mip level is continuous across a fold.
vec4 texel(vec2 uv) {
    vec2 folded = mix(uv, 1.0 - abs(mod(uv, 2.0) - 1.0), u_mirror);
    return textureGrad(u_texture, folded, dFdx(uv), dFdy(uv));
}
#ifdef ALPHA_MASK
uniform float u_alpha_cutoff;       // glTF alphaMode MASK: not drawn below it (-1: the part is opaque)
uniform float u_opacity;            // baseColorFactor's alpha
#endif
#endif

#ifdef DEPTH_CUE
in float v_depth;
uniform vec3 u_cue_color;      // I_dc
uniform vec2 u_cue_depth;      // eye-space depths where s = s_front and where s = s_back
uniform vec2 u_cue_s;          // s_front, s_back
#endif

layout(location = 0) out vec4 frag_color;

void main() {
#ifdef TEXTURED
    vec4 sampled = texel(v_uv);    // outside any branch: its derivatives need the whole quad
    vec3 od_texel = sampled.rgb;
#ifdef ALPHA_MASK
    if (sampled.a * u_opacity < u_alpha_cutoff) discard;
#endif
#endif
#if defined(SHADING_PHONG)
    vec3 geometric = cross(dFdx(v_position), dFdy(v_position));   // faces the viewer
#ifdef MATERIALS
    Surface S = part_surface(v_material, v_tint);
#else
    Surface S = scene_surface();
#endif
    Lit lit = illuminate_lit(v_position, shading_normal(v_normal, geometric, gl_FrontFacing), S);
#ifdef TEXTURED
    vec3 I = od_texel * lit.coefficient + lit.specular;
#else
    vec3 I = lit.coefficient + lit.specular;
#endif
#else
#ifdef TWO_SIDED
    vec3 I = gl_FrontFacing ? v_color : v_color_back;
#else
    vec3 I = v_color;
#endif
#ifdef TEXTURED
#ifdef TWO_SIDED
    I = od_texel * I + (gl_FrontFacing ? v_specular : v_specular_back);
#else
    I = od_texel * I + v_specular;
#endif
#endif
#endif
#ifdef DEPTH_CUE
    float t = clamp((u_cue_depth.y - v_depth) / (u_cue_depth.y - u_cue_depth.x), 0.0, 1.0);
    float s = mix(u_cue_s.y, u_cue_s.x, t);
    I = s * I + (1.0 - s) * u_cue_color;
#endif
    frag_color = vec4(I, 1.0);
}
