fn clip(pos: vec3f, p: Params) -> Clip {
    let r = rotation_xyz(p.rotate);
    let local = transpose(r) * (pos - p.center);
    let q = abs(local) - 0.5 * p.size;
    // The face nearest the point: the axis where q is largest.
    var axis = 0u;
    if (q.y > q.x && q.y >= q.z) {
        axis = 1u;
    } else if (q.z > q.x && q.z > q.y) {
        axis = 2u;
    }
    var outward = vec3f(0.0);
    outward[axis] = select(-1.0, 1.0, local[axis] >= 0.0);
    let face = r * outward;
    let inside_depth = -max(q.x, max(q.y, q.z));
    if (p.keep == 0u) {
        return Clip(inside_depth >= 0.0, inside_depth, face);
    }
    // Keep the outside: the cut face looks into the removed box.
    let outside_dist = length(max(q, vec3f(0.0)));
    return Clip(inside_depth <= 0.0, outside_dist, -face);
}

// Where along the ray the kept part can lie: the box itself when keeping the
// inside; anywhere when keeping the outside (the complement is two pieces).
fn clip_range(ray: Ray, p: Params) -> vec2f {
    if (p.keep == 1u) {
        return vec2f(-3.4e38, 3.4e38);
    }
    let r = rotation_xyz(p.rotate);
    let o = transpose(r) * (ray.origin - p.center);
    let d = transpose(r) * ray.dir;
    let h = 0.5 * p.size;
    return ray_box(o, d, -h, h);
}
