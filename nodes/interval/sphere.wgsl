fn interval(ray: Ray, ivs: Intervals, p: Params) -> Intervals {
    return cut_object(ivs, ray_sphere(ray.origin, ray.dir, p.center, p.radius), p.mode);
}
