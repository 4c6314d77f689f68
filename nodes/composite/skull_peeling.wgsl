// The state machine lives in the prelude (`skull_peel_step`): the clipped
// variant (`composite.clipped_skull_peeling`) and the skull mask pass
// (`pass.skull_mask`) run the very same one.
alias State = SkullPeel;

fn composite_init(p: Params) -> State {
    return skull_peel_init();
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params, bone: Sample) -> bool {
    let th = SkullThresholds(p.bone_threshold, p.skin_threshold, p.t1, p.t2);
    skull_peel_step(st, c, ctx, bone.value, th);
    return !skull_peel_settled(*st, ctx, th) || (*st).acc.a < p.ert;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.acc;
}
