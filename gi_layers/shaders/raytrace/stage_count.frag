#version 410 core
// Staged traversal, the loop's end test and the mask of finished rays. Drawn inside an
// occlusion query (samples passed) with the depth test "less" against the depth buffer
// the stage passes share (cleared to 1): a ray that is no longer active or waiting
// writes depth 0 and passes once, the first time it is seen finished, so the query
// counts the rays finished since the last round; unfinished rays write 1 and fail.
// The stage passes draw at depth 0.5 with "less or equal", so the early depth test
// skips every masked (finished) ray: late rounds shade only the rays still going.

#include "raytrace/grid.glsl"

uniform usampler2D u_state_info;

out float out_mark;

void main() {
    uint state = texelFetch(u_state_info, ivec2(gl_FragCoord.xy), 0).y;
    bool unfinished = state == uint(RAY_ACTIVE) || state == uint(RAY_WAIT);
    gl_FragDepth = unfinished ? 1.0 : 0.0;
    out_mark = 1.0;
}
