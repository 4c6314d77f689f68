fn modulate(c: vec4f, s: Sample, p: Params) -> vec4f {
    let d = distance(s.pos, p.center);
    let context = vec4f(c.rgb, c.a * p.context_opacity);
    // Weight of the focal colour: 1 inside, 0 outside, smooth across the rim.
    var w = select(0.0, 1.0, d <= p.radius);
    if (p.edge > 0.0) {
        w = 1.0 - smoothstep(p.radius - 0.5 * p.edge, p.radius + 0.5 * p.edge, d);
    }
    if (w <= 0.0) {
        return context;
    }
    let f = lut_lookup(p.lut, window01(s.value, p.window_center, p.window_width));
    return mix(context, vec4f(f.rgb, f.a * p.opacity), w);
}
