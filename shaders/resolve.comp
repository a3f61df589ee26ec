// Compute stage: the MSAA resolve of the float image (resolve.glsl) for the float read back.
// Premultiplied RGBA32F in, premultiplied RGBA32F out, GL rows.

layout(local_size_x = 8, local_size_y = 8) in;
layout(rgba32f, binding = 1) writeonly uniform image2D u_resolved;
uniform ivec2 u_size;

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= u_size.x || p.y >= u_size.y) return;
    imageStore(u_resolved, p, resolved(p));
}
