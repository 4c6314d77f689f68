fn classify(s: Sample, p: Params, volume0: FieldRef, volume1: FieldRef, volume2: FieldRef, volume3: FieldRef, input: FieldRef) -> vec4f {
    var vols = array<FieldRef, 4>(volume0, volume1, volume2, volume3);
    return classify_as(object_at(s.pos, field_nearest(input), p), s.pos, &vols, p);
}

fn classify_object(s: Sample, p: Params, volume0: FieldRef, volume1: FieldRef, volume2: FieldRef, volume3: FieldRef, input: FieldRef) -> ObjectHit {
    return last_hit;
}
