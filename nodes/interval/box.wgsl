fn interval(ray: Ray, ivs: Intervals, p: Params) -> Intervals {
    let r = rotation_xyz(p.rotate);
    let o = transpose(r) * (ray.origin - p.center);
    let d = transpose(r) * ray.dir;
    let h = 0.5 * p.size;
    let c = ray_box(o, d, -h, h);
    return cut_object(ivs, c, p.mode);
}
