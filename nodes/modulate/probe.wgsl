fn modulate(c: vec4f, s: Sample, p: Params) -> vec4f {
    if (distance(s.pos, p.center) <= p.radius) {
        let f = lut_lookup(p.lut, window01(s.value, p.window_center, p.window_width));
        return vec4f(f.rgb, f.a * p.opacity);
    }
    return vec4f(c.rgb, c.a * p.context_opacity);
}
