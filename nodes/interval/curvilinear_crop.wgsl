fn interval(ray: Ray, ivs: Intervals, p: Params, volume: FieldRef) -> Intervals {
    // `volume` is the derived depth-from-surface volume (mm), not the anatomy.
    if (p.crop_depth <= 0.0) {
        return ivs;
    }
    let step = frame.step.x;
    var budget = u32(frame.step.z);
    var out = intervals_empty();
    for (var i = 0u; i < ivs.count; i++) {
        // Kept pieces run from half a step before the first kept sample to
        // half a step after the last, so the sample loop meets the same samples.
        var open = false;
        var start = 0.0;
        var k = 0u;
        loop {
            let t = ivs.a[i] + (f32(k) + 0.5) * step;
            if (t > ivs.b[i] || budget == 0u) { break; }
            budget -= 1u;
            let keep = field_value(volume, ray.origin + t * ray.dir) > p.crop_depth;
            if (keep && !open) {
                open = true;
                start = max(t - 0.5 * step, ivs.a[i]);
            } else if (!keep && open) {
                open = false;
                intervals_push(&out, start, t - 0.5 * step);
            }
            k += 1u;
        }
        if (open) {
            intervals_push(&out, start, ivs.b[i]);
        }
    }
    return out;
}
