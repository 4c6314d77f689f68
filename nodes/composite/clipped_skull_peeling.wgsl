// region: 0 outside the incision, 1 inside it but outside the bone removal,
// 2 inside both. Decided once per ray, from the pixel.
struct State {
    peel: SkullPeel, // region 2: the prelude's skull peeling
    acc: vec4f,      // regions 0 and 1 (premultiplied)
    region: u32,
    on_bone: bool,   // region 1: the first bone sample has been met
}

fn composite_init(p: Params) -> State {
    var region = 0u;
    // Stencil: the bone removal only counts inside the incision.
    if (polygon_contains(p.incision, frag_pixel, frame.size.xy)) {
        region = select(1u, 2u, polygon_contains(p.bone_removal, frag_pixel, frame.size.xy));
    }
    return State(skull_peel_init(), vec4f(0.0), region, false);
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params, bone: Sample, outside: vec4f, skull: vec4f) -> bool {
    if ((*st).region == 2u) {
        var peel = (*st).peel;
        let th = SkullThresholds(p.bone_threshold, p.skin_threshold, p.t1, p.t2);
        skull_peel_step(&peel, c, ctx, bone.value, th);
        (*st).peel = peel;
        return !skull_peel_settled(peel, ctx, th) || peel.acc.a < p.ert;
    }
    var col = outside;
    if ((*st).region == 1u) {
        // Skin and soft tissue in front of the skull are skipped.
        if (!(*st).on_bone) {
            if (bone.value <= p.bone_threshold) { return true; }
            (*st).on_bone = true;
        }
        col = skull;
    }
    (*st).acc = composite_over((*st).acc, col, step_opacity(col.a, ctx.step));
    return (*st).acc.a < p.ert;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    if (st.region == 2u) { return st.peel.acc; }
    return st.acc;
}
