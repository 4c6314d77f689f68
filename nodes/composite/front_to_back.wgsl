struct State {
    acc: vec4f, // premultiplied
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0));
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    var a = clamp(c.a, 0.0, 1.0);
    if (a < 1.0) {
        a = 1.0 - pow(1.0 - a, ctx.step / frame.step.y);
    }
    (*st).acc += (1.0 - (*st).acc.a) * vec4f(c.rgb * a, a);
    return (*st).acc.a < p.ert;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.acc;
}
