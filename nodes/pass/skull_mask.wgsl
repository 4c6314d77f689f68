// The view depth the capture view's skull peeling keeps first, per pixel:
// the ray parameter (mm) of the first tissue sample behind the peel, T_FAR
// when the ray keeps nothing. Samples sit at a + (k + 1/2) step, as in the
// ray caster; the state machine is skull peeling's own (`skull_peel_step`).
fn pass_depth(ray: Ray, ivs: Intervals, p: Params, bone: FieldRef, mr: FieldRef) -> f32 {
    let step = frame.step.x;
    let budget = u32(frame.step.z);
    let th = SkullThresholds(p.bone_threshold, p.skin_threshold, p.t1, p.t2);
    var st = skull_peel_init();
    // Opacity 1 for tissue, 0 for anything else: the accumulation is non-zero
    // exactly from the first tissue sample the peel has not reset.
    var first = T_FAR;
    var index = 0u;
    for (var i = 0u; i < ivs.count; i++) {
        var k = 0u;
        loop {
            let t = ivs.a[i] + (f32(k) + 0.5) * step;
            if (t > ivs.b[i] || index >= budget) { break; }
            let pos = ray.origin + t * ray.dir;
            let tissue = select(0.0, 1.0, field_value(mr, pos) >= p.tissue);
            let before = st.acc.a;
            let ctx = SampleCtx(t, step, pos, -ray.dir, index, 1u, ObjectHit(0u, 0u, 0.0));
            skull_peel_step(&st, vec4f(1.0, 1.0, 1.0, tissue), ctx, field_value(bone, pos), th);
            if (st.acc.a <= 0.0) {
                first = T_FAR;
            } else if (before <= 0.0) {
                first = t;
            }
            if (st.acc.a > 0.0 && skull_peel_settled(st, ctx, th)) {
                return first; // behind the peel, past T2: nothing later resets it
            }
            k += 1u;
            index += 1u;
        }
    }
    if (st.acc.a > 0.0) {
        return first;
    }
    return T_FAR;
}
