fn classify(s: Sample, p: Params) -> vec4f {
    let x = window01(s.value, p.window_center, p.window_width);
    let y = length(s.gradient) / p.gradient_max;
    let c = lut2d_lookup(p.lut, x, y);
    return vec4f(c.rgb, c.a * p.opacity);
}
