struct State {
    best: vec4f,
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0));
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    if (ctx.inside > 0u) {
        (*st).best = max((*st).best, vec4f(c.rgb * c.a, c.a));
    }
    return true;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.best;
}
