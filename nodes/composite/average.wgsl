struct State {
    sum: vec4f,
    count: f32,
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0), 0.0);
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    if (ctx.inside > 0u) {
        (*st).sum += vec4f(c.rgb * c.a, c.a);
        (*st).count += 1.0;
    }
    return true;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    if (st.count == 0.0) {
        return vec4f(0.0);
    }
    return st.sum / st.count;
}
