// Compute stage: the illumination model at given points, for tests and diagnostics.
// Per point three vec4: P (xyz), the interpolated normal (xyz), the geometric normal (xyz) with
// w = 1 for a front face. Output: the intensity I (rgb).

layout(local_size_x = 64) in;
layout(std430, binding = 1) readonly buffer Inputs { vec4 u_inputs[]; };
layout(std430, binding = 2) writeonly buffer Outputs { vec4 u_outputs[]; };
uniform int u_count;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= uint(u_count)) return;
    vec3 P = u_inputs[3u * i].xyz;
    vec4 geometric = u_inputs[3u * i + 2u];
    vec3 N = shading_normal(u_inputs[3u * i + 1u].xyz, geometric.xyz, geometric.w > 0.5);
    u_outputs[i] = vec4(illuminate(P, N, scene_surface()), 0.0);
}
