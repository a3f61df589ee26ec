// Vertex stage. SHADING_FLAT | SHADING_GOURAUD | SHADING_PHONG; TWO_SIDED; DEPTH_CUE; MATERIALS.
// Flat: in_normal is the face normal and in_centroid the triangle's centroid (one intensity per face).
// MATERIALS: in_material is the vertex's row of the material table, in_tint its multiplier of Od.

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

#if defined(SHADING_PHONG)
out vec3 v_position;
out vec3 v_normal;
#ifdef MATERIALS
flat out float v_material;           // one part per triangle: vertices are split where parts meet
out vec3 v_tint;
#endif
#elif defined(SHADING_GOURAUD)
// the lecture's scanline interpolation is linear in screen space; centroid: with MSAA, a pixel on an
// edge is shaded inside its triangle, never extrapolated past the vertex colours
centroid noperspective out vec3 v_color;
#ifdef TWO_SIDED
centroid noperspective out vec3 v_color_back;
#endif
#else
flat out vec3 v_color;
#ifdef TWO_SIDED
flat out vec3 v_color_back;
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
    v_color = illuminate(P, in_normal, S);
#ifdef TWO_SIDED
    v_color_back = illuminate(P, -in_normal, S);
#endif
#endif
}
