struct State {
    acc: vec4f, // premultiplied
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0));
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    (*st).acc = composite_over((*st).acc, c, step_opacity(c.a, ctx.step));
    return (*st).acc.a < p.ert;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.acc;
}
