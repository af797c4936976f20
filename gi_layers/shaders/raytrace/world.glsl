// The world's radiance in a view-space direction: a uniform colour, or an
// equirectangular Environment Texture (gi_layers/core/raytrace/world.py), and for the
// map, importance sampling by its pixels' luminance x sin(theta) (one cumulative table
// in the texture's alpha) with the solid-angle density of each direction, for multiple
// importance sampling against the bounces.
//
// Cycles' equirectangular mapping of a world direction d (Z up):
//   u = 1/2 - atan2(d_y, d_x) / (2 pi),  v = 1 - acos(d_z) / pi,
// so d = (sin theta cos phi, sin theta sin phi, cos theta) with phi = pi - 2 pi u and
// theta = pi (1 - v). A uniform density in (u, v) is a density per solid angle of
// 1 / (2 pi^2 sin theta) (d omega = sin theta d theta d phi).

uniform vec3 u_world;                   // the uniform colour (without a map)
uniform bool u_world_map;
uniform sampler2D u_world_map_texture;  // rgb: radiance, bilinear, repeated in u; a: the
                                        // pixels' cumulative choice probability, row order
uniform mat3 u_view_to_map;
uniform ivec2 u_world_size;

#define WORLD_PI 3.14159265358979

vec2 world_uv(vec3 d_view) {
    vec3 d = normalize(u_view_to_map * d_view);
    return vec2(0.5 - atan(d.y, d.x) / (2.0 * WORLD_PI), 1.0 - acos(clamp(d.z, -1.0, 1.0)) / WORLD_PI);
}

vec3 world_radiance(vec3 d_view) {
    return u_world_map ? texture(u_world_map_texture, world_uv(d_view)).rgb : u_world;
}

float world_table(int index) {
    return index < 0 ? 0.0 : texelFetch(u_world_map_texture, ivec2(index % u_world_size.x, index / u_world_size.x), 0).a;
}

// The density per solid angle of a direction in pixel `index` at polar angle theta:
// the pixel's probability (the difference of its table entries) spread uniformly over
// its (u, v) area 1 / (W H), over d omega = 2 pi^2 sin(theta) du dv.
float pixel_density(int index, float sin_theta) {
    float p = world_table(index) - world_table(index - 1);
    return sin_theta > 0.0 ? p * float(u_world_size.x * u_world_size.y) / (2.0 * WORLD_PI * WORLD_PI * sin_theta) : 0.0;
}

// The density per solid angle with which sample_world picks direction d.
float world_density(vec3 d_view) {
    if (!u_world_map) return 0.0;
    vec2 uv = world_uv(d_view);
    ivec2 pixel = clamp(ivec2(uv * vec2(u_world_size)), ivec2(0), u_world_size - 1);
    return pixel_density(pixel.y * u_world_size.x + pixel.x, sin(WORLD_PI * (1.0 - uv.y)));
}

// A direction drawn from the map's density (u.x the pixel, u.yz the point inside it),
// and that density; false without a map or where the density vanishes (a pole).
bool sample_world(vec3 u, out vec3 wi, out float density) {
    density = 0.0; wi = vec3(0.0, 0.0, 1.0);
    if (!u_world_map) return false;
    int lo = 0, hi = u_world_size.x * u_world_size.y - 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (world_table(mid) < u.x) lo = mid + 1; else hi = mid;
    }
    ivec2 pixel = ivec2(lo % u_world_size.x, lo / u_world_size.x);
    vec2 uv = (vec2(pixel) + u.yz) / vec2(u_world_size);
    float phi = WORLD_PI - 2.0 * WORLD_PI * uv.x, theta = WORLD_PI * (1.0 - uv.y);
    vec3 d_map = vec3(sin(theta) * cos(phi), sin(theta) * sin(phi), cos(theta));
    wi = transpose(u_view_to_map) * d_map;  // a rotation's inverse
    density = pixel_density(lo, sin(theta));
    return density > 0.0;
}
