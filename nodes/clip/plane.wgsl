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
