fn classify(s: Sample, p: Params) -> vec4f {
    let x = window01(s.value, p.window_center, p.window_width);
    let c = lut_lookup(p.lut, x);
    return vec4f(c.rgb, c.a * p.opacity);
}
