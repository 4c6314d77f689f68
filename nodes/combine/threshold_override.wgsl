fn combine(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f {
    let k = min(max(p.override_input, 1u), N) - 1u;
    if (cs[k].a > p.level) {
        return cs[k];
    }
    var rgb = vec3f(0.0);
    var a = 0.0;
    for (var i = 0u; i < N; i++) {
        if (i != k) {
            rgb += cs[i].rgb * cs[i].a;
            a += cs[i].a;
        }
    }
    if (a <= 0.0) {
        return vec4f(0.0);
    }
    return vec4f(rgb / a, min(a, 1.0));
}
