struct State {
    acc: vec4f,  // premultiplied, of the current layer
    layer: u32,
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0), 0u);
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    let a = step_opacity(c.a, ctx.step);
    if ((*st).acc.a > p.high && a < p.low) {
        if ((*st).layer == p.layer) {
            return false; // the shown layer is complete
        }
        (*st).layer += 1u;
        (*st).acc = vec4f(0.0);
    }
    (*st).acc = composite_over((*st).acc, c, a);
    return true;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    if (st.layer != p.layer) {
        return vec4f(0.0);
    }
    return st.acc;
}
