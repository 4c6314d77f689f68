// Two-level compositing (Hadwiger et al. 2003; Beyer §5.4): consecutive
// samples of one object (ctx.object.id) form a segment. A front-to-back
// segment composites sample by sample; a MIP segment keeps the colour of its
// maximum-value sample and composites it once, when the segment ends.
// Unsegmented samples (id 0) composite front to back as usual.
struct State {
    acc: vec4f,      // premultiplied
    seg: u32,        // ctx.object.id of the open segment
    mip: u32,        // 1 while the open segment is a MIP segment that saw a sample
    best: vec4f,     // that segment's colour at its maximum (straight RGBA)
    best_value: f32, // and the maximum
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0), 0u, 0u, vec4f(0.0), 0.0);
}

// Closes the open segment: a MIP segment's maximum goes over what is in front of it.
fn close_segment(st: ptr<function, State>) {
    if ((*st).mip == 1u) {
        (*st).acc = composite_over((*st).acc, (*st).best, clamp((*st).best.a, 0.0, 1.0));
    }
    (*st).mip = 0u;
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params) -> bool {
    if (ctx.object.id != (*st).seg) {
        close_segment(st);
        (*st).seg = ctx.object.id;
    }
    if (ctx.object.mode == 1u) {
        if ((*st).mip == 0u || ctx.object.value > (*st).best_value) {
            (*st).best = c;
            (*st).best_value = ctx.object.value;
        }
        (*st).mip = 1u;
        return true;
    }
    (*st).acc = composite_over((*st).acc, c, step_opacity(c.a, ctx.step));
    return (*st).acc.a < p.ert;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    var s = st;
    close_segment(&s);
    return s.acc;
}
