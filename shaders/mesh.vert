// Vertex stage. SHADING_FLAT | SHADING_GOURAUD | SHADING_PHONG; TWO_SIDED; DEPTH_CUE; MATERIALS; TEXTURED.
// Flat: in_normal is the face normal and in_centroid the triangle's centroid (one intensity per face).
// MATERIALS: in_material is the vertex's row of the material table, in_tint its multiplier of Od.
// TEXTURED: in_uv the texture coordinates; flat and Gouraud pass the coefficient of the texel and
// the specular colour apart (fixed-function OpenGL's separate specular colour).

uniform mat4 u_mvp;
uniform mat4 u_view;

in vec3 in_position;
in vec3 in_normal;
#ifdef SHADING_FLAT
in vec3 in_centroid;
#endif
#ifdef MATERIALS
in float in_material;
in vec3 in_tint;
#endif
#ifdef TEXTURED
in vec2 in_uv;
centroid out vec2 v_uv;
#endif

#if defined(SHADING_GOURAUD)
// the lecture's scanline interpolation is linear in screen space; centroid: with MSAA, a pixel on an
// edge is shaded inside its triangle, never extrapolated past the vertex colours
#define LIGHT_VARYING centroid noperspective out
#else
#define LIGHT_VARYING flat out
#endif

#if defined(SHADING_PHONG)
out vec3 v_position;
out vec3 v_normal;
#ifdef MATERIALS
flat out float v_material;           // one part per triangle: vertices are split where parts meet
out vec3 v_tint;
#endif
#else
LIGHT_VARYING vec3 v_color;
#ifdef TWO_SIDED
LIGHT_VARYING vec3 v_color_back;
#endif
#ifdef TEXTURED
LIGHT_VARYING vec3 v_specular;
#ifdef TWO_SIDED
LIGHT_VARYING vec3 v_specular_back;
#endif
#endif
#endif
#ifdef DEPTH_CUE
out float v_depth;
#endif

void main() {
    gl_Position = u_mvp * vec4(in_position, 1.0);
#ifdef DEPTH_CUE
    v_depth = -(u_view * vec4(in_position, 1.0)).z;
#endif
#ifdef TEXTURED
    v_uv = in_uv;
#endif
#if defined(SHADING_PHONG)
    v_position = in_position;
    v_normal = in_normal;
#ifdef MATERIALS
    v_material = in_material;
    v_tint = in_tint;
#endif
#else
#ifdef SHADING_FLAT
    vec3 P = in_centroid;
#else
    vec3 P = in_position;
#endif
#ifdef MATERIALS
    Surface S = part_surface(in_material, in_tint);
#else
    Surface S = scene_surface();
#endif
#ifdef TEXTURED
    Lit front = illuminate_lit(P, in_normal, S);
    v_color = front.coefficient;
    v_specular = front.specular;
#ifdef TWO_SIDED
    Lit back = illuminate_lit(P, -in_normal, S);
    v_color_back = back.coefficient;
    v_specular_back = back.specular;
#endif
#else
    v_color = illuminate(P, in_normal, S);
#ifdef TWO_SIDED
    v_color_back = illuminate(P, -in_normal, S);
#endif
#endif
#endif
}
