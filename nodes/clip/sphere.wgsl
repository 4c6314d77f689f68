fn clip(pos: vec3f, p: Params) -> Clip {
    let off = pos - p.center;
    let dist = length(off);
    // At the very centre any direction is the normal; pick one that exists.
    var outward = vec3f(0.0, 0.0, 1.0);
    if (dist > 1e-9) {
        outward = off / dist;
    }
    let depth = p.radius - dist;
    if (p.keep == 0u) {
        return Clip(depth >= 0.0, depth, outward);
    }
    // Keep the outside: the cut face looks into the removed ball.
    return Clip(depth <= 0.0, -depth, -outward);
}

// Where along the ray the kept part can lie: the ball itself when keeping the
// inside; anywhere when keeping the outside (the complement is two pieces).
fn clip_range(ray: Ray, p: Params) -> vec2f {
    if (p.keep == 1u) {
        return vec2f(-3.4e38, 3.4e38);
    }
    return ray_sphere(ray.origin, ray.dir, p.center, p.radius);
}
