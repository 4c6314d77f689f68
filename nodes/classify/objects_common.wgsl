// Shared by classify.objects and classify.smooth_boundaries (first in their
// manifests' `body` lists): a sample classified as a given object of the
// node's object table (src/objects.rs). The object records come through the
// compiler-provided object_record / object_component.

// The segment the last classify put its sample in (classify_object returns it).
var<private> last_hit: ObjectHit;

// The object a label map says a world point belongs to; an invisible object
// is the background (object 0), so it renders as if its voxels were background.
fn object_at(pos: vec3f, labels: FieldRef, p: Params) -> u32 {
    let o = object_of_label(p.tables, field_value(labels, pos));
    if (o >= MAX_OBJECTS || object_record(o).info.w == 0u) {
        return 0u;
    }
    return o;
}

// The data volume of object `o` (its first component's).
fn object_field(o: u32, vols: ptr<function, array<FieldRef, 4>>) -> FieldRef {
    return (*vols)[min(object_component(object_record(o).info.y).tf.x, 3u)];
}

// Colour of the sample at `pos` as object `o` (Beyer Table 2: the object's
// volume through the object's table), sets last_hit. A blending object
// blends its components like combine.linear (opacity-weighted colours,
// summed weighted opacities). Shaded and iso modes read the first
// component's gradient: central differences through field_value, six
// trilinear fetches (48 voxels) per sample that needs them.
fn classify_as(o: u32, pos: vec3f, vols: ptr<function, array<FieldRef, 4>>, p: Params) -> vec4f {
    last_hit = ObjectHit(0u, 0u, 0.0);
    let rec = object_record(o);
    if (rec.info.w == 0u) {
        return vec4f(0.0);
    }
    // The object's own clip box (Beyer Table 1, tex_clipmin/max): outside, nothing.
    if (any(pos < rec.clip_min.xyz) || any(pos > rec.clip_max.xyz)) {
        return vec4f(0.0);
    }
    let mode = rec.info.x;
    var rgb = vec3f(0.0);
    var alpha = 0.0;
    var value0 = 0.0;
    var rgb0 = vec3f(0.0);
    var normal0 = vec3f(0.0);
    for (var k = 0u; k < rec.info.z; k++) {
        let comp = object_component(rec.info.y + k);
        let f = (*vols)[min(comp.tf.x, 3u)];
        let value = field_value(f, pos);
        let x = window01(value, comp.window.x, comp.window.y);
        var g = vec3f(0.0);
        if (comp.tf.z == 1u || (k == 0u && (mode == 1u || mode == 3u))) {
            g = field_gradient(f, pos);
        }
        var c: vec4f;
        if (comp.tf.z == 1u) {
            c = lut2d_lookup(p.tables + comp.tf.y, x, length(g) / comp.window.w);
        } else {
            c = lut_lookup(p.tables + comp.tf.y, x);
        }
        if (k == 0u) {
            value0 = value;
            rgb0 = c.rgb;
            normal0 = field_normal(f.slot, g);
        }
        let a = c.a * comp.window.z;
        rgb += c.rgb * a;
        alpha += a;
    }
    var col = vec4f(0.0);
    if (alpha > 0.0) {
        col = vec4f(rgb / alpha, min(alpha, 1.0));
    }
    col.a *= rec.clip_max.w;
    let light = vec4f(p.ambient, p.diffuse, p.specular, p.shininess);
    last_hit = ObjectHit(o + 1u, 0u, value0);
    if (mode == 1u) {
        col = headlight_phong(col, normal0, view_dir_at(pos), light);
    } else if (mode == 2u) {
        last_hit.mode = 1u;
    } else if (mode == 3u) {
        col = vec4f(0.0);
        if (value0 >= rec.clip_min.w) {
            col = headlight_phong(vec4f(rgb0, rec.clip_max.w), normal0, view_dir_at(pos), light);
        }
    }
    return col;
}
