// The scene's lights (gi_layers/core/raytrace/lights.py packs them) and one irradiance
// sample of each, as Cycles samples the light's shape.
//
// u_lights: RGBA32F, LIGHT_TEXELS texels per light in one row:
//   0  position.xyz (view space), kind (0 point, 1 sun, 2 spot, 3 area)
//   1  direction.xyz the light points along (its -Z axis), 1 if it casts shadows
//   2  axis_u.xyz (unit), half extent along it (area)
//   3  axis_v.xyz (unit), half extent along it (area)
//   4  radiance.rgb of the emitting shape (point/spot of radius 0: intensity; sun:
//      irradiance at normal incidence), 1 ellipse / 2 sphere flags
//   5  radius (point/spot) or tan(half angle) (sun), cos(half spot angle), spot
//      smoothstep width (1 - cos(half angle)) * blend, 0
//
// An irradiance sample E of light l at a point p with shading normal n is an unbiased
// estimate of  E_l = integral over the light's shape of L cos(theta_s) d(omega)
// (times the spot cone), with theta_s the angle to n; the sample's direction and
// distance are where its shadow ray goes. Each shape is sampled the way Cycles 4.x/5.x
// treats it (checked against Cycles renders in tests/test_shadows.py):
//   - point and spot lights with Soft Falloff (Blender's default): a disk of the
//     light's radius through its centre, facing p, sampled uniformly by area:
//     E = L cos_s cos_l A / d^2 with A = pi r^2 (area sampling, pdf 1/A);
//   - without Soft Falloff: the sphere, sampled uniformly within the cone it
//     subtends (solid angle Omega = 2 pi (1 - cos theta_max), sin theta_max = r / |c - p|):
//     E = L cos_s Omega;
//   - sun: directions within the sun's angular radius, as a disk of radius
//     tan(angle / 2) perpendicular to the light (E = S cos_s: the sun's strength is its
//     irradiance at normal incidence);
//   - area: uniformly over the rectangle or ellipse, one-sided (it emits along its
//     direction): E = L cos_s cos_l A / d^2.
// Spot lights are attenuated by smoothstep((cos a - cos half) / width) of the angle a
// between the spot's axis and the direction from its centre to p (no extra cosine:
// Cycles 4.x, measured against Blender 5.3).

uniform sampler2D u_lights;
uniform int u_light_count;

// LIGHT_TEXELS and the kinds LIGHT_POINT, LIGHT_SUN, LIGHT_SPOT, LIGHT_AREA come from
// gi_layers/core/gpu_layout.py.
#define LIGHT_PI 3.14159265358979

struct Light {
    int kind;
    vec3 position, direction, axis_u, axis_v, radiance;
    float half_u, half_v, radius, cos_half_spot, spot_width;
    bool cast_shadow, ellipse, sphere;
};

Light light_at(int index) {
    int base = index * LIGHT_TEXELS;
    vec4 t0 = texelFetch(u_lights, ivec2(base, 0), 0);
    vec4 t1 = texelFetch(u_lights, ivec2(base + 1, 0), 0);
    vec4 t2 = texelFetch(u_lights, ivec2(base + 2, 0), 0);
    vec4 t3 = texelFetch(u_lights, ivec2(base + 3, 0), 0);
    vec4 t4 = texelFetch(u_lights, ivec2(base + 4, 0), 0);
    vec4 t5 = texelFetch(u_lights, ivec2(base + 5, 0), 0);
    Light l;
    l.kind = int(t0.w + 0.5);
    l.position = t0.xyz; l.direction = t1.xyz; l.cast_shadow = t1.w > 0.5;
    l.axis_u = t2.xyz; l.half_u = t2.w; l.axis_v = t3.xyz; l.half_v = t3.w;
    l.radiance = t4.xyz;
    int flags = int(t4.w + 0.5);
    l.ellipse = (flags & 1) != 0; l.sphere = (flags & 2) != 0;
    l.radius = t5.x; l.cos_half_spot = t5.y; l.spot_width = t5.z;
    return l;
}

// Shirley & Chiu's concentric map of the unit square onto the unit disk (1997).
vec2 light_disk(vec2 u) {
    vec2 s = 2.0 * u - 1.0;
    if (s.x == 0.0 && s.y == 0.0) return vec2(0.0);
    float r, phi;
    if (abs(s.x) > abs(s.y)) { r = s.x; phi = 0.78539816 * (s.y / s.x); }
    else { r = s.y; phi = 1.57079633 - 0.78539816 * (s.x / s.y); }
    return r * vec2(cos(phi), sin(phi));
}

// Orthonormal basis (t, b) perpendicular to unit n (Duff et al. 2017, JCGT 6(1)).
void light_frame(vec3 n, out vec3 t, out vec3 b) {
    float sign_z = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sign_z + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + sign_z * n.x * n.x * a, sign_z * c, -sign_z * n.x);
    b = vec3(c, sign_z + n.y * n.y * a, -n.y);
}

float spot_factor(Light l, vec3 p) {
    if (l.kind != LIGHT_SPOT) return 1.0;
    float c = dot(l.direction, normalize(p - l.position));
    if (l.spot_width <= 0.0) return c > l.cos_half_spot ? 1.0 : 0.0;
    return smoothstep(0.0, 1.0, (c - l.cos_half_spot) / l.spot_width);
}

// One sample of light l at p (shading normal n, unit) from the uniform pair u: the
// direction wi towards the sampled point, its distance (GRID_INFINITY-like 3e38 for the
// sun) and the irradiance estimate (RGB). False when it contributes nothing.
bool sample_light(Light l, vec3 p, vec3 n, vec2 u, out vec3 wi, out float dist, out vec3 irradiance) {
    irradiance = vec3(0.0); wi = n; dist = 0.0;
    if (l.kind == LIGHT_SUN) {
        vec3 t, b;
        light_frame(-l.direction, t, b);
        vec2 d = light_disk(u) * l.radius;
        wi = normalize(-l.direction + t * d.x + b * d.y);
        dist = 3.0e38;
        float cs = dot(n, wi);
        if (cs <= 0.0) return false;
        irradiance = l.radiance * cs;
        return true;
    }
    vec3 q, to;
    float weight;  // E / L / cos_s
    if (l.kind == LIGHT_AREA) {
        vec2 s = l.ellipse ? light_disk(u) : 2.0 * u - 1.0;
        q = l.position + l.axis_u * (s.x * l.half_u) + l.axis_v * (s.y * l.half_v);
        to = q - p;
        float d2 = dot(to, to);
        if (d2 <= 0.0) return false;
        dist = sqrt(d2);
        wi = to / dist;
        float cl = -dot(l.direction, wi);
        if (cl <= 0.0) return false;
        float area = (l.ellipse ? LIGHT_PI : 4.0) * l.half_u * l.half_v;
        weight = cl * area / d2;
    } else {
        to = l.position - p;
        float c2 = dot(to, to);
        if (c2 <= 0.0) return false;
        float center = sqrt(c2);
        vec3 axis = to / center;
        if (l.radius <= 0.0) {
            wi = axis; dist = center;
            weight = 1.0 / c2;  // radiance holds the intensity
        } else if (l.sphere) {
            if (center <= l.radius) return false;  // inside the sphere: no cone to sample
            float sin2 = l.radius * l.radius / c2;
            float cos_max = sqrt(max(0.0, 1.0 - sin2));
            float ct = 1.0 - u.x * (1.0 - cos_max);
            float st = sqrt(max(0.0, 1.0 - ct * ct));
            float phi = 2.0 * LIGHT_PI * u.y;
            vec3 t, b;
            light_frame(axis, t, b);
            wi = normalize(axis * ct + (t * cos(phi) + b * sin(phi)) * st);
            // Distance to the near side of the sphere along wi.
            float proj = center * ct;
            dist = proj - sqrt(max(0.0, l.radius * l.radius - c2 + proj * proj));
            weight = 2.0 * LIGHT_PI * (1.0 - cos_max);
        } else {
            vec3 t, b;
            light_frame(-axis, t, b);
            vec2 d = light_disk(u) * l.radius;
            q = l.position + t * d.x + b * d.y;
            to = q - p;
            float d2 = dot(to, to);
            dist = sqrt(d2);
            wi = to / dist;
            float cl = dot(axis, wi);  // the disk faces p: its normal is -axis
            if (cl <= 0.0) return false;
            weight = cl * LIGHT_PI * l.radius * l.radius / d2;
        }
        weight *= spot_factor(l, p);
    }
    float cs = dot(n, wi);
    if (cs <= 0.0 || weight <= 0.0) return false;
    irradiance = l.radiance * (cs * weight);
    return true;
}

float luminance(vec3 c) {
    return dot(c, vec3(0.2126, 0.7152, 0.0722));
}
