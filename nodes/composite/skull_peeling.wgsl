// phase: 0 before the skin, 1 between skin and bone (accumulating, may be
// peeled), 2 inside bone, 3 behind bone (accumulating the brain), 4 no bone
// in front of the brain (T1): plain front-to-back from the skin on.
struct State {
    acc: vec4f,       // premultiplied
    phase: u32,
    // Distances count samples (index differences times the step), so a
    // threshold that falls on the sample grid decides the same way everywhere.
    skin_index: u32,  // sample number of the first skin sample
    exit_index: u32,  // sample number where the ray last left bone
    exit_acc: vec4f,  // the accumulation at that point (T2 drops what follows)
}

fn composite_init(p: Params) -> State {
    return State(vec4f(0.0), 0u, 0u, 0u, vec4f(0.0));
}

fn accumulate(st: ptr<function, State>, c: vec4f, ctx: SampleCtx) {
    (*st).acc = composite_over((*st).acc, c, step_opacity(c.a, ctx.step));
}

fn composite(st: ptr<function, State>, c: vec4f, ctx: SampleCtx, p: Params, bone: Sample) -> bool {
    let is_bone = bone.value > p.bone_threshold;
    if ((*st).phase == 0u) {
        if (bone.value <= p.skin_threshold && !is_bone) {
            accumulate(st, c, ctx); // in front of the skin: nothing dense, but keep what is there
            return true;
        }
        (*st).phase = 1u;
        (*st).skin_index = ctx.index;
    }
    if ((*st).phase == 1u) {
        if (p.t1 > 0.0 && f32(ctx.index - (*st).skin_index) * ctx.step > p.t1) {
            (*st).phase = 4u; // no bone near the skin: none in front of the brain
        } else if (is_bone) {
            (*st).acc = vec4f(0.0);
            (*st).phase = 2u;
            return true;
        }
    }
    if ((*st).phase == 2u) {
        if (is_bone) { return true; }
        (*st).phase = 3u;
        (*st).exit_index = ctx.index;
        (*st).exit_acc = (*st).acc;
    }
    if ((*st).phase == 3u && is_bone) {
        if (p.t2 > 0.0 && f32(ctx.index - (*st).exit_index) * ctx.step <= p.t2) {
            (*st).acc = (*st).exit_acc; // the same bone: drop the tissue in between
            (*st).phase = 2u;
            return true;
        }
    }
    accumulate(st, c, ctx);
    // Early termination only where nothing can reset the accumulation any
    // more: not before the bone (opaque skin must not end the ray before the
    // skull resets it), not within T2 of the bone's exit (a bone met there
    // drops what was gathered since: the diploe between the skull's tables),
    // but behind the bone once T2 has passed, or with no bone in front (T1).
    let settled = (*st).phase == 4u
        || ((*st).phase == 3u && (p.t2 <= 0.0 || f32(ctx.index - (*st).exit_index) * ctx.step > p.t2));
    return !settled || (*st).acc.a < p.ert;
}

fn composite_finish(st: State, p: Params) -> vec4f {
    return st.acc;
}
