fn combine(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f {
    var rgb = vec3f(0.0);
    var a = 0.0;
    for (var i = 0u; i < N; i++) {
        var w = 1.0;
        if (i < 4u) {
            w = p.weights[i];
        }
        let ai = cs[i].a * w;
        rgb += cs[i].rgb * ai;
        a += ai;
    }
    if (a <= 0.0) {
        return vec4f(0.0);
    }
    return vec4f(rgb / a, min(a, 1.0));
}
