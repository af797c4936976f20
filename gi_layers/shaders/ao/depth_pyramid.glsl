// The depth pyramid (passes/gtao_depth.py) as the slice searches read it: the surface
// point under a fractional pixel, the level a sample reads, and how far a slice's
// search runs on screen. Shared by GTAO (ao/gtao.frag) and the screen-space indirect
// light (gi/indirect_ss.frag); include common/view.glsl first.

uniform sampler2D u_depth_mips;  // full resolution pyramid, searched (u_size is the full size)
uniform vec2 u_mip_origin;       // pixel q reads the pyramid at (q + u_mip_origin) / u_mip_size
uniform vec2 u_mip_size;
uniform float u_radius;          // R, view units: how far the search reaches

// The surface point seen through the fractional pixel q, read from the depth pyramid
// (passes/gtao_depth.py) at `level`: bilinear in the quantity a affine on screen over a
// plane (1 / depth under perspective, depth orthographic), so the point is exact on
// planes at every level. A sample must lie on the surface and in its slice: a texel
// centre leaves the slice by up to half a texel, and a texel's depth taken at q's
// position leaves the surface; either reads a flat floor as occluding itself. Normals
// are not used: a shading normal's tangent plane, extrapolated at grazing angles, lifts
// points off the surface (dark speckles on a smooth head near its silhouette), where a
// chord of a convex surface stays under it.
//   Across a depth step an interpolated point would be made up on the view ray between
// the two surfaces, in mid-air: behind an object's silhouette, in front of a wall,
// within R and high, a speckled halo of occlusion round every object. The pyramid
// holds a^2 beside a, so the same bilinear read gives the spread of the four texels,
//     sigma_a^2 = E[a^2] - E[a]^2,   in depth  sigma_d = sigma_a |dd/da| (= sigma_a d^2),
// and the made-up point lies within about sigma_d of a real surface. Where sigma_d
// exceeds STEP_SPREAD * R the nearest texel is taken whole, at its own centre, so no
// point is made up between a foreground and a background. On a plane, a sample within
// R reads texels at most 2 / MIP_SAMPLING_SPAN of its offset wide (mip_level), across
// which the plane's depth changes by at most about R / 5, so sigma_d stays near R / 10:
// planes are always interpolated.
const float STEP_SPREAD = 0.25;

bool surface_point(vec2 q, float level, out vec3 point) {
    vec2 moments = textureLod(u_depth_mips, (q + u_mip_origin) / u_mip_size, level).rg;
    float affine = moments.x;
    if (!(affine > 0.0)) return false;  // background (perspective): open sky
    float depth = u_orthographic ? affine : 1.0 / affine;
    float spread = sqrt(max(moments.y - affine * affine, 0.0)) * (u_orthographic ? 1.0 : depth * depth);
    if (spread <= STEP_SPREAD * u_radius) {
        point = view_position(q, depth);
        return true;
    }
    float texel_px = exp2(level);
    ivec2 nearest = ivec2(floor((q + u_mip_origin) / texel_px));
    affine = texelFetch(u_depth_mips, nearest, int(level)).r;
    if (!(affine > 0.0)) return false;
    point = view_position((vec2(nearest) + 0.5) * texel_px - u_mip_origin, u_orthographic ? affine : 1.0 / affine);
    return true;
}

// The pyramid level a sample `offset_px` pixels from its pixel reads: one whose texels
// are about 1 / MIP_SAMPLING_SPAN of that distance (XeGTAO's DepthMIPSamplingOffset is
// log2 of this span, 3.3). An occluder a tenth of its distance across still shows at
// that level and subtends about 1/10 rad there; what is finer is averaged, not aliased
// from one pixel to the next, and far reads stay within a small texture footprint.
const float MIP_SAMPLING_SPAN = 9.85;

float mip_level(float offset_px) {
    return clamp(floor(log2(offset_px / MIP_SAMPLING_SPAN)), 0.0, float(GTAO_DEPTH_MIPS - 1));
}

// Pixels from this pixel to the screen trace of the farthest point of the slice disk
// of radius R round p on the side of s (a unit vector of the slice, orthogonal to v):
// under perspective, where the camera's tangent to that circle touches it (near
// points project larger, so R / depth is not enough); orthographic, R itself.
float search_extent(vec2 centre, vec3 p, vec3 v, vec3 s, vec2 dir_px, vec2 pixels_per_plane) {
    float most = length(u_size);
    if (u_orthographic) return min(most, u_radius * length(s.xy * pixels_per_plane));
    float dist = length(p);
    if (u_radius >= dist) return most;             // the camera is inside the sphere
    float sin_b = u_radius / dist;
    vec3 tangent = -v * sqrt(1.0 - sin_b * sin_b) + s * sin_b;  // from the camera
    if (tangent.z > -1e-6) return most;              // runs off behind the image plane
    return clamp(dot(project_to_pixel(tangent) - centre, dir_px), 0.0, most);
}
