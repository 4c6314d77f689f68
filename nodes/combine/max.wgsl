fn combine(cs: array<vec4f, N>, ss: array<Sample, N>, p: Params) -> vec4f {
    // Per channel, the maximum of the premultiplied colours; opacity the maximum opacity.
    var rgb = vec3f(0.0);
    var a = 0.0;
    for (var i = 0u; i < N; i++) {
        rgb = max(rgb, cs[i].rgb * cs[i].a);
        a = max(a, cs[i].a);
    }
    if (a <= 0.0) {
        return vec4f(0.0);
    }
    return vec4f(min(rgb / a, vec3f(1.0)), a);
}
