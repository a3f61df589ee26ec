// The MSAA resolve shared by both read backs (resolve.comp for the float image, clamp8.comp for
// the 8-bit one): the mean of the samples, summed in sample order, so that the two read backs see
// the same values bit for bit. MULTISAMPLE: the image is a multisample texture of u_samples.

#ifdef MULTISAMPLE
layout(binding = 0) uniform sampler2DMS u_image;
uniform int u_samples;

vec4 resolved(ivec2 p) {
    vec4 sum = texelFetch(u_image, p, 0);
    for (int s = 1; s < u_samples; ++s) {
        sum += texelFetch(u_image, p, s);
    }
    return sum / float(u_samples);
}
#else
layout(binding = 0) uniform sampler2D u_image;

vec4 resolved(ivec2 p) {
    return texelFetch(u_image, p, 0);
}
#endif
