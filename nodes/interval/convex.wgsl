fn interval(ray: Ray, ivs: Intervals, p: Params) -> Intervals {
    let planes = array<vec4f, 8>(p.plane0, p.plane1, p.plane2, p.plane3, p.plane4, p.plane5, p.plane6, p.plane7);
    var c = vec2f(-T_FAR, T_FAR);
    var any_plane = false;
    for (var i = 0u; i < 8u; i++) {
        let pl = planes[i];
        if (dot(pl.xyz, pl.xyz) > 0.0) {
            let h = ray_halfspace(ray.origin, ray.dir, pl.xyz, pl.w);
            c = vec2f(max(c.x, h.x), min(c.y, h.y));
            any_plane = true;
        }
    }
    if (!any_plane) {
        // No planes: an empty object (inclusion keeps nothing, exclusion everything).
        c = vec2f(1.0, -1.0);
    }
    return cut_object(ivs, c, p.mode);
}
