fn transform(p: Params) -> mat4x4f {
    let r = radians(p.rotate);
    let cx = cos(r.x); let sx = sin(r.x);
    let cy = cos(r.y); let sy = sin(r.y);
    let cz = cos(r.z); let sz = sin(r.z);
    let rx = mat4x4f(vec4f(1.0, 0.0, 0.0, 0.0), vec4f(0.0, cx, sx, 0.0), vec4f(0.0, -sx, cx, 0.0), vec4f(0.0, 0.0, 0.0, 1.0));
    let ry = mat4x4f(vec4f(cy, 0.0, -sy, 0.0), vec4f(0.0, 1.0, 0.0, 0.0), vec4f(sy, 0.0, cy, 0.0), vec4f(0.0, 0.0, 0.0, 1.0));
    let rz = mat4x4f(vec4f(cz, sz, 0.0, 0.0), vec4f(-sz, cz, 0.0, 0.0), vec4f(0.0, 0.0, 1.0, 0.0), vec4f(0.0, 0.0, 0.0, 1.0));
    let s = mat4x4f(vec4f(p.scale.x, 0.0, 0.0, 0.0), vec4f(0.0, p.scale.y, 0.0, 0.0), vec4f(0.0, 0.0, p.scale.z, 0.0), vec4f(0.0, 0.0, 0.0, 1.0));
    let t = mat4x4f(vec4f(1.0, 0.0, 0.0, 0.0), vec4f(0.0, 1.0, 0.0, 0.0), vec4f(0.0, 0.0, 1.0, 0.0), vec4f(p.translate, 1.0));
    return p.matrix * t * rz * ry * rx * s;
}
