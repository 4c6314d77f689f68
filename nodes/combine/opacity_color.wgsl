fn combine(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f {
    let a = cs[0];
    let b = cs[N - 1u];
    var w = p.color_weight;
    if (p.follow_color_opacity == 1u) {
        w = w * b.a;
    }
    return vec4f(mix(a.rgb, b.rgb, w), a.a);
}
