// Fragment stage: per-pixel lighting (Phong shading) or the interpolated colour; depth cue; float out.

#if defined(SHADING_PHONG)
in vec3 v_position;
in vec3 v_normal;
#ifdef MATERIALS
flat in float v_material;
in vec3 v_tint;
#endif
#elif defined(SHADING_GOURAUD)
centroid noperspective in vec3 v_color;
#ifdef TWO_SIDED
centroid noperspective in vec3 v_color_back;
#endif
#else
flat in vec3 v_color;
#ifdef TWO_SIDED
flat in vec3 v_color_back;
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
#if defined(SHADING_PHONG)
    vec3 geometric = cross(dFdx(v_position), dFdy(v_position));   // faces the viewer
#ifdef MATERIALS
    Surface S = part_surface(v_material, v_tint);
#else
    Surface S = scene_surface();
#endif
    vec3 I = illuminate(v_position, shading_normal(v_normal, geometric, gl_FrontFacing), S);
#elif defined(TWO_SIDED)
    vec3 I = gl_FrontFacing ? v_color : v_color_back;
#else
    vec3 I = v_color;
#endif
#ifdef DEPTH_CUE
    float t = clamp((u_cue_depth.y - v_depth) / (u_cue_depth.y - u_cue_depth.x), 0.0, 1.0);
    float s = mix(u_cue_s.y, u_cue_s.x, t);
    I = s * I + (1.0 - s) * u_cue_color;
#endif
    frag_color = vec4(I, 1.0);
}
