fn ray(pixel: vec2f, p: Params) -> Ray {
    let r = camera_ray(pixel);
    let n = frame.forward.xyz;
    let dn = dot(r.dir, n);
    if (abs(dn) < 1e-8) { return r; }
    let hit = r.origin + dot(p.center - r.origin, n) / dn * r.dir;
    if (distance(hit, p.center) >= p.radius) { return r; }
    let fp = p.center - p.focal_distance * n;
    let q = p.center + (hit - p.center) / p.magnification;
    return Ray(fp, normalize(q - fp), 1u);
}

fn ray_focal(ray: Ray, ivs: Intervals, p: Params, volume: FieldRef) -> vec4f {
    let step = frame.step.x;
    var budget = u32(frame.step.z);
    for (var i = 0u; i < ivs.count; i++) {
        var k = 0u;
        loop {
            let t = ivs.a[i] + (f32(k) + 0.5) * step;
            if (t > ivs.b[i] || budget == 0u) { break; }
            budget -= 1u;
            let c = lut_lookup(p.lut, window01(field_value(volume, ray.origin + t * ray.dir), p.window_center, p.window_width));
            if (c.a >= p.threshold && c.a > 0.0) {
                return vec4f(c.rgb, 1.0);
            }
            k += 1u;
        }
    }
    return vec4f(0.0);
}
