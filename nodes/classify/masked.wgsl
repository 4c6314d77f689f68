fn classify(s: Sample, p: Params, mask: Sample) -> vec4f {
    let x = window01(s.value, p.window_center, p.window_width);
    if (mask.value > p.threshold) {
        let c = lut_lookup(p.lut_inside, x);
        return vec4f(c.rgb, c.a * p.opacity_inside);
    }
    let c = lut_lookup(p.lut_outside, x);
    return vec4f(c.rgb, c.a * p.opacity_outside);
}
