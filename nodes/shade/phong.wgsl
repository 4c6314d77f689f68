fn shade(c: vec4f, s: Sample, view_dir: vec3f, p: Params) -> vec4f {
    if (dot(s.normal, s.normal) < 0.25) {
        return c;
    }
    // Two-sided: turn the normal towards the viewer.
    let n = select(-s.normal, s.normal, dot(s.normal, view_dir) >= 0.0);
    var l = view_dir;
    if (p.light == 1u) {
        l = normalize(frame.light.xyz);
    }
    let diff = max(dot(n, l), 0.0);
    let h = normalize(l + view_dir);
    let spec = pow(max(dot(n, h), 0.0), p.shininess);
    let rgb = c.rgb * (p.ambient + p.diffuse * diff) + vec3f(p.specular * spec);
    return vec4f(min(rgb, vec3f(1.0)), c.a);
}
