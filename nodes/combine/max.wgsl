fn combine(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f {
    var best = vec4f(0.0);
    for (var i = 0u; i < N; i++) {
        if (cs[i].a > best.a) {
            best = cs[i];
        }
    }
    return best;
}
