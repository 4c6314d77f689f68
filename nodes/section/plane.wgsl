fn section_t(ray: Ray, p: Params) -> f32 {
    let n = normalize(p.normal);
    let dn = dot(ray.dir, n);
    if (abs(dn) < 1e-8) { return -1.0; }
    return dot(p.point - ray.origin, n) / dn;
}

fn section(ray: Ray, t: f32, p: Params, volume: FieldRef) -> vec4f {
    let pos = ray.origin + t * ray.dir;
    let v = (volume.voxel_from_world * vec4f(pos, 1.0)).xyz;
    if (any(v < vec3f(-0.5)) || any(v > volume.dims - vec3f(0.5))) { return vec4f(0.0); }
    let c = lut_lookup(p.lut, window01(field_value(volume, pos), p.window_center, p.window_width));
    return vec4f(c.rgb, p.opacity);
}
