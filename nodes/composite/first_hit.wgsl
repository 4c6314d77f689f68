struct State {
    hit: vec4f,
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0));
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    if (c.a >= p.threshold && c.a > 0.0) {
        (*st).hit = vec4f(c.rgb, 1.0);
        return false;
    }
    return true;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.hit;
}
