// Compute stage: MSAA resolve, tone "clamp" and 8-bit quantisation of the float image, on the
// GPU, so that 3 bytes a pixel are read back instead of 16 (app/renderer_8bit.py).
//
// Per pixel, exactly app/tone.py clamp_to_8bit's float32 fast path: q = rint(clip(I) * a * 255),
// where I is the straight intensity (= the premultiplied value for a = 1; 0 for a = 0). The
// operations are *, clamp and roundEven, which GLSL rounds correctly, so q equals numpy's.
// A pixel is "unsure" where that path is not exact: partly covered (0 < a < 1), x * 255 within
// float32 rounding of a half-integer, NaN or Inf. Unsure pixels are appended (premultiplied value
// and index) for the host to redo in float64; past u_capacity the host redoes the whole image.
//
// Output: the RGB bytes of the image top row first, as the PNG rows want them; invocation g
// writes pixels 4g .. 4g + 3 (in that order), which are exactly the three words 3g .. 3g + 2.
// The groups are laid out in rows of at most MAX_GROUPS_X (a dispatch has at least 65535 a side).

layout(local_size_x = 64) in;
// u_image and resolved(p) (the MSAA resolve): resolve.glsl, premultiplied RGBA, GL rows
layout(std430, binding = 3) writeonly buffer Packed { uint u_packed[]; };
layout(std430, binding = 4) buffer Count { uint u_unsure_count; };
layout(std430, binding = 5) writeonly buffer UnsureValues { vec4 u_unsure_values[]; };
layout(std430, binding = 6) writeonly buffer UnsureIndex { uint u_unsure_index[]; };
uniform ivec2 u_size;
uniform uint u_capacity;

const float HALF_MARGIN = 1.0 / 32768.0;  // tone.py _HALF_MARGIN (2^-15)

// The quantised RGB of pixel i (top row first); lists it if unsure. 0 past the image.
uvec3 quantized(uint i) {
    uint width = uint(u_size.x);
    if (i >= width * uint(u_size.y)) return uvec3(0u);
    ivec2 p = ivec2(int(i % width), u_size.y - 1 - int(i / width));
    vec4 c = resolved(p);
    float a = clamp(c.a, 0.0, 1.0);
    vec3 x = a > 0.0 ? c.rgb : vec3(0.0);
    vec3 y = clamp(x, 0.0, 1.0) * a * 255.0;
    vec3 q = roundEven(y);
    vec3 d = abs(y - q);
    bool unsure = (a > 0.0 && a < 1.0) || !(max(max(d.x, d.y), d.z) < 0.5 - HALF_MARGIN)
        || any(isnan(c)) || any(isinf(c));
    if (unsure) {
        uint slot = atomicAdd(u_unsure_count, 1u);
        if (slot < u_capacity) {
            u_unsure_values[slot] = c;
            u_unsure_index[slot] = i;
        }
    }
    return uvec3(clamp(q, 0.0, 255.0));
}

void main() {
    uint g = gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x + gl_GlobalInvocationID.x;
    if (4u * g >= uint(u_size.x) * uint(u_size.y)) return;
    uvec3 a = quantized(4u * g), b = quantized(4u * g + 1u), c = quantized(4u * g + 2u),
          d = quantized(4u * g + 3u);
    u_packed[3u * g] = a.r | (a.g << 8u) | (a.b << 16u) | (b.r << 24u);
    u_packed[3u * g + 1u] = b.g | (b.b << 8u) | (c.r << 16u) | (c.g << 24u);
    u_packed[3u * g + 2u] = c.b | (d.r << 8u) | (d.g << 16u) | (d.b << 24u);
}
