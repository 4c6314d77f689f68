// The state machine lives in the prelude (`skull_peel_step`): the skull mask
// pass (`pass.skull_mask`) runs the very same one.
alias State = SkullPeel;

fn composite_init(p: Params) -> State {
    return skull_peel_init();
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params, bone: Sample) -> bool {
    skull_peel_step(st, c, ctx, bone.value, SkullThresholds(p.bone_threshold, p.skin_threshold, p.t1, p.t2));
    // No early termination before the bone: opaque skin must not end the ray
    // before the skull resets it.
    return (*st).phase < 3u || (*st).acc.a < p.ert;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.acc;
}
