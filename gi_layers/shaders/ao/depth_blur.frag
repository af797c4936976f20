#version 410 core
// Depth-buffer unsharp masking (Luft, Colditz & Deussen 2006): one direction of the
// separable Gaussian per draw, and in the second draw the darkening term itself.
//
// v is depth normalised to the covered range, v = (D - D_min) / (D_max - D_min), with
// background taking D_max (v = 1), so the far side of a silhouette against the sky
// darkens too. The wanted quantity is the difference Delta = G * v - v; it is summed
// directly as weighted differences of taps to the centre, sum w_i (v_i - v_c), rather
// than as a blurred value minus v: where every tap has the centre's depth the terms
// are exact zeros, so flat regions come out exactly 1, not 1 - float noise.
//
//  horizontal (u_vertical false): out = (sum_i w_i (v(x+i) - v(x)),  v(x))  = (h - v, v)
//  vertical   (u_vertical true):  Delta = sum_j w_j (h(y+j) - v(y)), where
//                                 h - v(y) = (h - v)(y+j) + (v(y+j) - v(y));
//                                 out = clamp(1 + strength * min(Delta + noise, 0), u_floor, 1)
//
// Beyond the image border the signal is continued by point reflection about the edge
// pixel, f(e - k) = 2 f(e) - f(e + k): a depth ramp (a floor running out of the frame)
// continues as a ramp, so the frame edge itself never reads as a depth step. That
// continuation commutes with the other direction's blur, so two 1-D passes still make
// the 2-D Gaussian of the continued image.

uniform sampler2D u_depth;   // G-buffer planar depth, 0 = background
uniform sampler2D u_rows;    // vertical pass: RG = (h - v, v) of the horizontal pass
uniform bool u_vertical;
uniform int u_radius;        // taps each side
uniform float u_weights[193];// normalised Gaussian weights by |offset| (sum over -r..r = 1)
uniform float u_depth_min;
uniform float u_depth_max;
uniform float u_inv_range;   // 1 / (D_max - D_min)
uniform float u_noise;       // |Delta| below this is float noise (shrunk towards 0)
uniform float u_strength;    // lambda
uniform float u_floor;       // 1 - max_darkening
layout(location = 0) out vec4 out_value;

float normalised(ivec2 p) {
    float d = texelFetch(u_depth, p, 0).r;
    return ((d > 0.0 ? d : u_depth_max) - u_depth_min) * u_inv_range;
}

// Pixel `q` of the line through the centre along the blur axis, and its point
// reflection about the edge pixel where q lies outside [0, last].
ivec2 g_origin;  // pixel 0 of the line
ivec2 g_step;
int g_last;

ivec2 line_pixel(int q) {
    return g_origin + g_step * clamp(q, 0, g_last);
}

// Horizontal pass: v at q, continued beyond the edges.
float v_at(int q) {
    if (q < 0) return 2.0 * normalised(g_origin) - normalised(line_pixel(-q));
    if (q > g_last) return 2.0 * normalised(line_pixel(g_last)) - normalised(line_pixel(2 * g_last - q));
    return normalised(line_pixel(q));
}

// Vertical pass: (h - v, v) at q, continued beyond the edges; returns h(q) - v_centre
// as (h - v)(q) + (v(q) - v_centre) so that equal depths give an exact 0.
float h_minus(int q, float v_centre) {
    if (q >= 0 && q <= g_last) {
        vec2 t = texelFetch(u_rows, line_pixel(q), 0).rg;
        return t.x + (t.y - v_centre);
    }
    int edge = q < 0 ? 0 : g_last;
    vec2 e = texelFetch(u_rows, line_pixel(edge), 0).rg;
    vec2 m = texelFetch(u_rows, line_pixel(2 * edge - q), 0).rg;
    return (2.0 * e.x - m.x) + ((2.0 * e.y - m.y) - v_centre);
}

void main() {
    ivec2 centre = ivec2(gl_FragCoord.xy);
    int axis = u_vertical ? 1 : 0;
    g_step = u_vertical ? ivec2(0, 1) : ivec2(1, 0);
    int c = centre[axis];
    g_origin = centre - g_step * c;
    g_last = textureSize(u_depth, 0)[axis] - 1;
    // Offsets 1..inside have both taps within the image: no edge handling in that loop.
    int inside = min(u_radius, min(c, g_last - c));

    if (!u_vertical) {
        float v = normalised(centre);
        float sum = 0.0;
        for (int i = 1; i <= inside; ++i) {
            float a = normalised(centre - g_step * i), b = normalised(centre + g_step * i);
            sum += u_weights[i] * ((a - v) + (b - v));
        }
        for (int i = inside + 1; i <= u_radius; ++i) {
            sum += u_weights[i] * ((v_at(c - i) - v) + (v_at(c + i) - v));
        }
        out_value = vec4(sum, v, 0.0, 0.0);
        return;
    }

    vec2 here = texelFetch(u_rows, centre, 0).rg;
    float v = here.y;
    float delta = u_weights[0] * here.x;
    for (int j = 1; j <= inside; ++j) {
        vec2 a = texelFetch(u_rows, centre - g_step * j, 0).rg;
        vec2 b = texelFetch(u_rows, centre + g_step * j, 0).rg;
        delta += u_weights[j] * ((a.x + (a.y - v)) + (b.x + (b.y - v)));
    }
    for (int j = inside + 1; j <= u_radius; ++j) {
        delta += u_weights[j] * (h_minus(c - j, v) + h_minus(c + j, v));
    }
    float darkened = 1.0 + u_strength * min(delta + u_noise, 0.0);
    out_value = vec4(clamp(darkened, u_floor, 1.0), delta, 0.0, 0.0);
}
