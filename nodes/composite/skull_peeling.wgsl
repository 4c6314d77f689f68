// The state machine is the prelude's `skull_peel_step` (shared with
// composite.clipped_skull_peeling).
alias State = SkullPeel;

fn composite_init(p: Params) -> State {
    return skull_peel_init();
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params, bone: Sample) -> bool {
    return skull_peel_step(st, c, ctx, bone.value, p.bone_threshold, p.skin_threshold, p.t1, p.t2, p.ert);
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.acc;
}
