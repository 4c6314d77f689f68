struct State {
    low: vec4f,
    seen: u32,
}

fn composite_init(p: Params) -> State {
    return State(vec4f(1.0), 0u);
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    if (ctx.inside > 0u) {
        (*st).low = min((*st).low, vec4f(c.rgb * c.a, c.a));
        (*st).seen = 1u;
    }
    return true;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    if (st.seen == 0u) {
        return vec4f(0.0);
    }
    return st.low;
}
