// Beyer §5.5: a sample whose search along ± the gradient of its object's
// volume meets another object is a boundary sample, re-classified by eq. 1.
fn smooth_object(o: u32, pos: vec3f, labels: FieldRef, vols: ptr<function, array<FieldRef, 4>>, p: Params) -> u32 {
    let rec = object_record(o);
    let f = object_field(o, vols);
    let g = field_gradient(f, pos);
    let len = length(g);
    if (len <= normal_floor(frame.volumes[min(f.slot, NV - 1u)].range)) {
        return o;
    }
    let dir = g / len;
    for (var i = 1u; i <= u32(rec.boundary.y); i++) {
        for (var side = 0u; side < 2u; side++) {
            let q = pos + select(-1.0, 1.0, side == 0u) * f32(i) * rec.boundary.z * dir;
            let adj = object_at(q, labels, p);
            if (adj != o) {
                let iso_cur = rec.boundary.x;
                let iso_adj = object_record(adj).boundary.x;
                // Each intensity from its own object's volume (§5.5, last paragraph).
                let i_cur = field_value(f, pos);
                let i_adj = field_value(object_field(adj, vols), pos);
                if (i_adj > iso_adj && (iso_adj > iso_cur || i_cur < iso_cur)) {
                    return adj;
                }
                return o;
            }
        }
    }
    return o;
}

fn classify(s: Sample, p: Params, volume0: FieldRef, volume1: FieldRef, volume2: FieldRef, volume3: FieldRef, input: FieldRef) -> vec4f {
    var vols = array<FieldRef, 4>(volume0, volume1, volume2, volume3);
    let labels = field_nearest(input);
    var o = object_at(s.pos, labels, p);
    if (p.enabled == 1u) {
        o = smooth_object(o, s.pos, labels, &vols, p);
    }
    return classify_as(o, s.pos, &vols, p);
}

fn classify_object(s: Sample, p: Params, volume0: FieldRef, volume1: FieldRef, volume2: FieldRef, volume3: FieldRef, input: FieldRef) -> ObjectHit {
    return last_hit;
}
