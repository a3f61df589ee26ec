// The illumination model of DESIGN.md section 2, shared by both stages.
// Variant defines (only what the scene needs is compiled):
//   HAS_DIRECTIONAL, HAS_POINT      light kinds present (point lights carry attenuation)
//   LIGHTS_UNIFORM                  NUM_DIR_LIGHTS, NUM_POINT_LIGHTS are constants (<= 8 each), the
//                                   lights a uniform block: loops the compiler can unroll
//   LIGHTS_STORAGE                  more lights of a kind: counted at run time, a storage buffer
//   SPECULAR_PHONG | SPECULAR_BLINN specular term (absent when Ks = 0 or there are no lights)
//   NAIVE_SPECULAR                  pow(cos, m): kept only to prove the stable form is needed
//   VIEWER_LOCAL                    V per point (else constant u_view_dir)
//   MATERIALS                       per-part materials: rows of a table, picked per vertex
//   TEXTURED                        Od times a texel: the sums are kept apart (Lit) so that the
//                                   texel multiplies the ambient and diffuse terms only
//   UBER                            evaluate every term for every light slot at runtime (benchmark)

struct Light {
    vec4 position;    // directional: unit vector towards the light; point: position (normalised space)
    vec4 color;       // rgb = Ip
    vec4 attenuation; // c1, c2, c3 (point lights)
};

// lights [0, DIR_COUNT) are directional, the next POINT_COUNT are point lights
#if defined(LIGHTS_UNIFORM)
layout(std140, binding = 0) uniform LightBlock { Light u_lights[NUM_DIR_LIGHTS + NUM_POINT_LIGHTS]; };
#define DIR_COUNT NUM_DIR_LIGHTS
#define POINT_COUNT NUM_POINT_LIGHTS
#elif defined(LIGHTS_STORAGE)
layout(std430, binding = 0) readonly buffer LightBlock { Light u_lights[]; };
uniform int u_num_directional;
uniform int u_num_point;
#define DIR_COUNT u_num_directional
#define POINT_COUNT u_num_point
#endif

// The material at a point: the model's effective colours (Od folded in) and the exponent.
struct Surface {
    vec3 ambient;   // Ia * Ka * Od
    vec3 diffuse;   // Kd * Od
    vec3 specular;  // Ks * Os
    float m;        // specular exponent, >= 0
    vec3 emission;  // E, added unlit (never textured); 0 but for glTF emissiveFactor
};

#ifdef MATERIALS
struct MaterialRow {
    vec4 ambient;     // rgb = Ia * Ka * Od of the part
    vec4 diffuse;     // rgb = Kd * Od
    vec4 specular_m;  // rgb = Ks * Os, w = m
    vec4 emission;    // rgb = E
};
layout(std430, binding = 7) readonly buffer MaterialBlock { MaterialRow u_materials[]; };

// The part's row (``index``: the row number, exact in a float) with the corner colour ``tint``
// multiplying Od (so the ambient and diffuse colours).
Surface part_surface(float index, vec3 tint) {
    MaterialRow row = u_materials[int(index + 0.5)];
    return Surface(row.ambient.rgb * tint, row.diffuse.rgb * tint, row.specular_m.rgb, row.specular_m.w,
                   row.emission.rgb);
}
#else
uniform vec3 u_ambient_term;     // Ia * Ka * Od
uniform vec3 u_diffuse_color;    // Kd * Od
uniform vec3 u_specular_color;   // Ks * Os
uniform float u_m;               // specular exponent, >= 0

Surface scene_surface() {
    return Surface(u_ambient_term, u_diffuse_color, u_specular_color, u_m, vec3(0.0));
}
#endif
uniform vec3 u_eye;              // viewer position (local viewer)
uniform vec3 u_view_dir;         // unit vector towards the viewer (infinite viewer)
uniform float u_distance_scale;  // normalised distance -> attenuation units
#ifdef UBER
uniform int u_uber_flags;        // bit 0 specular, 1 blinn, 2 local viewer
#endif

const float TINY2 = 1e-30;

vec3 safe_normalize(vec3 v, vec3 fallback) {
    float l2 = dot(v, v);
    return l2 > TINY2 ? v * inversesqrt(l2) : fallback;
}

// Phong shading's per-pixel normal: the interpolated normal renormalised and turned towards the
// viewer on back faces; where the interpolated normals cancel, the face's own normal
// (``geometric``, already facing the viewer).
vec3 shading_normal(vec3 interpolated, vec3 geometric, bool front_facing) {
    float l2 = dot(interpolated, interpolated);
    if (l2 > TINY2) {
        vec3 N = interpolated * inversesqrt(l2);
        return front_facing ? N : -N;
    }
    return safe_normalize(geometric, vec3(0.0, 0.0, 1.0));
}

// ln(1 - x) for 0 <= x < 1, accurate also where 1 - x rounds to 1 in float32.
float log1m(float x) {
    if (x < 0.03) {
        return -x * (1.0 + x * (0.5 + x * (1.0 / 3.0 + x * (0.25 + x * 0.2))));
    }
    return log(1.0 - x);
}

// cos^m of the angle between two unit vectors a, b, from x = 1 - cos = |a - b|^2 / 2.
float cos_power(vec3 a, vec3 b, float m) {
#ifdef NAIVE_SPECULAR
    float c = dot(a, b);
    return c > 0.0 ? pow(c, m) : 0.0;
#else
    vec3 d = a - b;
    float x = 0.5 * dot(d, d);
    if (x >= 1.0) return 0.0;           // angle >= 90 degrees
    return exp(m * log1m(x));           // m = 0: exp(0) = 1, log1m(x) is finite for x < 1
#endif
}

float specular_factor(vec3 N, vec3 L, vec3 V, float n_dot_l, bool blinn, float m) {
    if (blinn) {
        vec3 h = L + V;
        if (dot(h, h) <= 1e-12) return 0.0;  // L = -V: no half-vector
        return cos_power(N, normalize(h), m);
    }
    vec3 R = 2.0 * n_dot_l * N - L;
    return cos_power(R, V, m);
}

// One light's terms before Ip: Kd Od max(N.L, 0) and Ks Os spec (both 0 where N.L <= 0).
struct Terms {
    vec3 diffuse;
    vec3 specular;
};

Terms light_terms(vec3 N, vec3 L, vec3 V, Surface S) {
    Terms t = Terms(vec3(0.0), vec3(0.0));
    float n_dot_l = dot(N, L);
    if (n_dot_l <= 0.0) return t;
    t.diffuse = S.diffuse * n_dot_l;
#ifdef UBER
    if ((u_uber_flags & 1) != 0) t.specular = S.specular * specular_factor(N, L, V, n_dot_l, (u_uber_flags & 2) != 0, S.m);
#elif defined(SPECULAR_PHONG)
    t.specular = S.specular * specular_factor(N, L, V, n_dot_l, false, S.m);
#elif defined(SPECULAR_BLINN)
    t.specular = S.specular * specular_factor(N, L, V, n_dot_l, true, S.m);
#endif
    return t;
}

// The model's sums at a point: ``coefficient`` = Ia Ka Od + sum f_att Ip Kd Od max(N.L, 0), what a
// texel of Od multiplies, and ``specular`` = sum f_att Ip Ks Os spec, never textured (DESIGN.md
// section 3), plus the emission E. Without TEXTURED each light adds its diffuse + specular to
// ``coefficient``, and I = coefficient + E.
struct Lit {
    vec3 coefficient;
    vec3 specular;
};

void add_light(inout Lit lit, float f, vec3 Ip, Terms t) {
#ifdef TEXTURED
    lit.coefficient += f * (Ip * t.diffuse);
    lit.specular += f * (Ip * t.specular);
#else
    lit.coefficient += f * (Ip * (t.diffuse + t.specular));
#endif
}

// f_att = min(1, 1 / (c1 + c2 d + c3 d^2)), without dividing by zero.
float attenuation(vec3 c, float d) {
    float denom = c.x + d * (c.y + d * c.z);
    return denom <= 1.0 ? 1.0 : 1.0 / denom;
}

// I = Ia Ka Od + sum_i f_att,i Ip,i [Kd Od max(N.L, 0) + Ks Os spec_i], as its two sums (Lit);
// P, N in normalised space, N unit.
Lit illuminate_lit(vec3 P, vec3 N, Surface S) {
    Lit lit = Lit(S.ambient, S.emission);  // E: added unlit, beside the specular colour
    vec3 V = u_view_dir;
#if defined(UBER)
    if ((u_uber_flags & 4) != 0) V = safe_normalize(u_eye - P, N);
#elif defined(VIEWER_LOCAL)
    V = safe_normalize(u_eye - P, N);
#endif
#if defined(UBER)
    for (int i = 0; i < DIR_COUNT + POINT_COUNT; ++i) {
        Light light = u_lights[i];
        vec3 to_light = light.position.xyz - P * light.position.w;
        float d = length(to_light);
        vec3 L = safe_normalize(to_light, N);
        float f = light.position.w > 0.5 ? attenuation(light.attenuation.xyz, d * u_distance_scale) : 1.0;
        add_light(lit, f, light.color.rgb, light_terms(N, L, V, S));
    }
#else
#ifdef HAS_DIRECTIONAL
    for (int i = 0; i < DIR_COUNT; ++i) {
        add_light(lit, 1.0, u_lights[i].color.rgb, light_terms(N, u_lights[i].position.xyz, V, S));
    }
#endif
#ifdef HAS_POINT
    for (int i = DIR_COUNT; i < DIR_COUNT + POINT_COUNT; ++i) {
        vec3 to_light = u_lights[i].position.xyz - P;
        float d = length(to_light);
        vec3 L = safe_normalize(to_light, N);  // a light on the surface shines along N
        float f = attenuation(u_lights[i].attenuation.xyz, d * u_distance_scale);
        add_light(lit, f, u_lights[i].color.rgb, light_terms(N, L, V, S));
    }
#endif
#endif
    return lit;
}

// The intensity I (no texture): the two sums added.
vec3 illuminate(vec3 P, vec3 N, Surface S) {
    Lit lit = illuminate_lit(P, N, S);
    return lit.coefficient + lit.specular;
}
