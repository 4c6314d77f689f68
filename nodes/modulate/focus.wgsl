fn modulate(c: vec4f, s: Sample, p: Params, focus: Point) -> vec4f {
    let d = max(length(s.pos - focus.pos) - p.radius, 0.0) / p.width;
    var f = 1.0;
    if (p.falloff == 0u) {
        f = clamp(1.0 - d, 0.0, 1.0);
    } else if (p.falloff == 1u) {
        f = 1.0 - smoothstep(0.0, 1.0, d);
    } else {
        f = exp(-0.5 * d * d);
    }
    let grey = vec3f(luminance(c.rgb));
    let rgb = mix(grey, c.rgb, mix(p.min_saturation, 1.0, f));
    return vec4f(rgb, c.a * mix(p.min_opacity, 1.0, f));
}
