fn transform(p: Params) -> mat4x4f {
    let r = rotation_xyz(p.rotate);
    let rot = mat4x4f(vec4f(r[0], 0.0), vec4f(r[1], 0.0), vec4f(r[2], 0.0), vec4f(0.0, 0.0, 0.0, 1.0));
    let s = mat4x4f(vec4f(p.scale.x, 0.0, 0.0, 0.0), vec4f(0.0, p.scale.y, 0.0, 0.0), vec4f(0.0, 0.0, p.scale.z, 0.0), vec4f(0.0, 0.0, 0.0, 1.0));
    let t = mat4x4f(vec4f(1.0, 0.0, 0.0, 0.0), vec4f(0.0, 1.0, 0.0, 0.0), vec4f(0.0, 0.0, 1.0, 0.0), vec4f(p.translate, 1.0));
    return p.matrix * t * rot * s;
}
