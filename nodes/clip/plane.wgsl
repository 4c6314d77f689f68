fn clip(pos: vec3f, p: Params, plane: Plane) -> Clip {
    let len = length(plane.normal);
    if (len < 1e-9) {
        // A zero normal defines no plane: keep everything.
        return Clip(true, 3.4e38, vec3f(0.0));
    }
    var n = plane.normal / len;
    if (p.flip == 1u) {
        n = -n;
    }
    // Signed distance to this volume's plane; positive on the removed side.
    let d = dot(pos - plane.point, n) - select(p.offset, -p.offset, p.flip == 1u);
    return Clip(d <= 0.0, -d, n);
}

// Where along the ray the kept half-space lies (lets the ray caster skip the rest).
fn clip_range(ray: Ray, p: Params, plane: Plane) -> vec2f {
    let len = length(plane.normal);
    if (len < 1e-9) {
        return vec2f(-3.4e38, 3.4e38);
    }
    var n = plane.normal / len;
    if (p.flip == 1u) {
        n = -n;
    }
    let d0 = dot(ray.origin - plane.point, n) - select(p.offset, -p.offset, p.flip == 1u);
    let dn = dot(ray.dir, n);
    if (abs(dn) < 1e-12) {
        return select(vec2f(1.0, -1.0), vec2f(-3.4e38, 3.4e38), d0 <= 0.0);
    }
    let t = -d0 / dn;
    return select(vec2f(t, 3.4e38), vec2f(-3.4e38, t), dn > 0.0);
}
