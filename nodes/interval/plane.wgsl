fn interval(ray: Ray, ivs: Intervals, p: Params) -> Intervals {
    let n = normalize(p.normal);
    let sigma = select(-1.0, 1.0, dot(ray.origin - p.point, n) >= 0.0);
    let m = sigma * n;
    let d = dot(m, p.point);
    var keep: vec2f;
    if (p.mode == 0u) {
        keep = ray_halfspace(ray.origin, ray.dir, m, d);
    } else if (p.mode == 1u) {
        keep = ray_halfspace(ray.origin, ray.dir, -m, -d);
    } else {
        let front = ray_halfspace(ray.origin, ray.dir, m, d);
        let back = ray_halfspace(ray.origin, ray.dir, -m, p.thickness - d);
        keep = vec2f(max(front.x, back.x), min(front.y, back.y));
    }
    return intervals_intersect(ivs, intervals_one(keep.x, keep.y));
}
