fn interval(ray: Ray, ivs: Intervals, p: Params, band: FieldRef) -> Intervals {
    let step = frame.step.x;
    var budget = u32(frame.step.z);
    for (var i = 0u; i < ivs.count; i++) {
        var prev = 0.0;
        var k = 0u;
        loop {
            let t = ivs.a[i] + (f32(k) + 0.5) * step;
            if (t > ivs.b[i] || budget == 0u) { break; }
            budget -= 1u;
            let f = field_value(band, ray.origin + t * ray.dir);
            if (f >= p.value) {
                var hit = t;
                if (k > 0u && f > prev) {
                    hit = t - step + (p.value - prev) / (f - prev) * step;
                }
                let a = hit + p.d1;
                return intervals_intersect(ivs, intervals_one(a, a + p.d2));
            }
            prev = f;
            k += 1u;
        }
    }
    return intervals_empty();
}
