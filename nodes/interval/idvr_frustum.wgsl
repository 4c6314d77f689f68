// Pass 1: per pixel, the VOI's deepest sample (x), its length along the ray (y),
// its first sample (z), and whether the ray met it at all (w).
fn pre_pass(ray: Ray, ivs: Intervals, p: Params, voi: FieldRef) -> vec4f {
    let step = frame.step.x;
    var budget = u32(frame.step.z);
    var last = 0.0;
    var first = 0.0;
    var len = 0.0;
    var hit = 0.0;
    for (var i = 0u; i < ivs.count; i++) {
        var k = 0u;
        loop {
            let t = ivs.a[i] + (f32(k) + 0.5) * step;
            if (t > ivs.b[i] || budget == 0u) { break; }
            budget -= 1u;
            if (field_value(voi, ray.origin + t * ray.dir) >= p.voi_threshold) {
                if (hit == 0.0) { first = t; }
                last = t;
                len += step;
                hit = 1.0;
            }
            k += 1u;
        }
    }
    return vec4f(last, len, first, hit);
}

// Pass 2: the frustum cutout, from the pass-1 texels around this pixel.
fn interval(ray: Ray, ivs: Intervals, p: Params, voi: FieldRef, depth: texture_2d<f32>) -> Intervals {
    if (ivs.count == 0u) { return ivs; }
    let size = vec2i(textureDimensions(depth));
    let px = vec2i(floor(frag_pixel));
    let d = i32(p.d);
    let s = max(i32(p.stride), 1);
    var nearest = 3.4e38;
    var longest = -1.0;
    var depth_d = 0.0;
    for (var dy = -d; dy <= d; dy += s) {
        for (var dx = -d; dx <= d; dx += s) {
            let q = px + vec2i(dx, dy);
            if (any(q < vec2i(0)) || any(q >= size)) { continue; }
            let texel = textureLoad(depth, q, 0);
            if (texel.w > 0.0) {
                nearest = min(nearest, length(vec2f(f32(dx), f32(dy))));
                if (texel.y > longest) {
                    longest = texel.y;
                    depth_d = texel.x;
                }
            }
        }
    }
    if (longest < 0.0) { return ivs; } // no VOI nearby: nothing is cut
    let r1_max = sqrt(2.0) * f32(d);
    let r1 = select(r1_max, min(p.r1, r1_max), p.r1 > 0.0);
    let r2 = min(p.r2, r1);
    let entry = ivs.a[0];
    let rv = max(depth_d - entry, 0.0); // |RV_d|: the VOI's back face below the ray's entry
    var c = rv;
    if (nearest > r2) {
        c = rv - rv * (nearest - r2) / max(r1 - r2, 1e-6);
    }
    if (c <= 0.0) { return ivs; }
    return intervals_intersect(ivs, intervals_one(entry + c, T_FAR));
}
